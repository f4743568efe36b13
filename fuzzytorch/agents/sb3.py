"""What a user would pick instead: PPO and SAC from Stable-Baselines3 on the Gymnasium env (``pip install -e
".[sb3]"``).

SB3 owns its training loop, so these methods do not run through the engine: each registers a **runner**
(:data:`SB3_RUNNER`, training's ``run_sb3``, imported only when a run needs it) that trains one SB3 model per
learner (seed ``seed + k``) on ``fuzzytorch/PursuitEvasion-v0`` against the classical opponent, from the trainer's
training starts, for the same episodes budget, and writes the trainer's ``results.json``, checkpoints and
TensorBoard charts (:mod:`fuzzytorch.training.sb3`). What the rest of the library sees of a trained model is
:class:`NetworkPolicyAgent`: the deterministic policies of the ``L`` models as one batched network, so that the
periodic greedy selection, the evaluation, ``best.pt`` and the report treat them as any other method.

The schemas hold the SB3 hyper-parameters that a user is most likely to change, with SB3's own defaults (a test
checks them against the installed SB3); everything else is SB3's default.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor, nn

from fuzzytorch import rng
from fuzzytorch._checks import check_range
from fuzzytorch.agents.base import Agent, State, sub

SB3_RUNNER = "fuzzytorch.training.sb3:run_sb3"  # the runner's name: agents never import training


def _check_net_arch(net_arch: list[int]) -> None:
    if len(net_arch) == 0 or any(not isinstance(n, int) or n < 1 for n in net_arch):
        raise ValueError(f"method.net_arch must be a non-empty list of layer sizes >= 1, got {list(net_arch)!r}")


@dataclass
class PPOConfig:
    """``method=ppo``: Stable-Baselines3's PPO with its ``MlpPolicy`` (a 64-64 tanh network for the policy and
    another for the value; the deterministic action is the Gaussian's mean, clipped to the steering limit).

    Attributes:
        learning_rate, n_steps, batch_size, n_epochs, gamma, gae_lambda, clip_range, ent_coef: SB3's PPO arguments
            (their SB3 defaults).
        net_arch: hidden layer sizes of the policy and value networks (SB3's ``policy_kwargs["net_arch"]``).
    """

    name: str = "ppo"
    learning_rate: float = 3e-4
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    net_arch: list[int] = field(default_factory=lambda: [64, 64])

    activation = "tanh"  # of SB3's MlpPolicy for PPO (not a field: fixed by the policy)
    squash = False  # the deterministic action is clipped to the steering limit

    def __post_init__(self) -> None:
        p = "method"
        check_range(p, "learning_rate", self.learning_rate, 0, None, low_open=True)
        check_range(p, "n_steps", self.n_steps, 2, None)
        check_range(p, "batch_size", self.batch_size, 2, None)
        check_range(p, "n_epochs", self.n_epochs, 1, None)
        check_range(p, "gamma", self.gamma, 0, 1)
        check_range(p, "gae_lambda", self.gae_lambda, 0, 1)
        check_range(p, "clip_range", self.clip_range, 0, None, low_open=True)
        check_range(p, "ent_coef", self.ent_coef, 0, None)
        _check_net_arch(self.net_arch)

    def sb3_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of ``stable_baselines3.PPO``."""
        keys = ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "ent_coef")
        return {**{k: getattr(self, k) for k in keys}, "policy_kwargs": {"net_arch": list(self.net_arch)}}


@dataclass
class SACConfig:
    """``method=sac``: Stable-Baselines3's SAC with its ``MlpPolicy`` (256-256 ReLU networks; the deterministic
    action is ``tanh`` of the Gaussian's mean, scaled to the steering limit).

    Attributes:
        learning_rate, buffer_size, learning_starts, batch_size, tau, gamma, train_freq, gradient_steps: SB3's SAC
            arguments (their SB3 defaults: one gradient step per environment step).
        net_arch: hidden layer sizes of the actor and the critics.
    """

    name: str = "sac"
    learning_rate: float = 3e-4
    buffer_size: int = 1_000_000
    learning_starts: int = 100
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = 1
    net_arch: list[int] = field(default_factory=lambda: [256, 256])

    activation = "relu"
    squash = True

    def __post_init__(self) -> None:
        p = "method"
        check_range(p, "learning_rate", self.learning_rate, 0, None, low_open=True)
        check_range(p, "buffer_size", self.buffer_size, 1, None)
        check_range(p, "learning_starts", self.learning_starts, 0, None)
        check_range(p, "batch_size", self.batch_size, 1, None)
        check_range(p, "tau", self.tau, 0, 1, low_open=True)
        check_range(p, "gamma", self.gamma, 0, 1)
        check_range(p, "train_freq", self.train_freq, 1, None)
        check_range(p, "gradient_steps", self.gradient_steps, 1, None)
        _check_net_arch(self.net_arch)

    def sb3_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of ``stable_baselines3.SAC``."""
        keys = ("learning_rate", "buffer_size", "learning_starts", "batch_size", "tau", "gamma", "train_freq",
                "gradient_steps")
        return {**{k: getattr(self, k) for k in keys}, "policy_kwargs": {"net_arch": list(self.net_arch)}}


class BatchedMLP(nn.Module):
    """``L`` independent multilayer perceptrons ``sizes[0] -> … -> sizes[-1]`` with one activation between layers
    and a linear output (SB3's policy networks, one per learner), float32 as SB3 trains them.

    Args:
        sizes: layer sizes, input first.
        learners: ``L``.
        activation: "tanh" or "relu".

    Shape:
        - Input: ``(L, *, sizes[0])``.  Output: ``(L, *, sizes[-1])``.

    Examples::

        >>> net = BatchedMLP([4, 64, 64, 1], learners=3, activation="tanh")
        >>> net(torch.zeros(3, 5, 4)).shape
        torch.Size([3, 5, 1])
    """

    def __init__(self, sizes: list[int], learners: int, activation: str, device: torch.device | str = "cpu"
                 ) -> None:
        super().__init__()
        if activation not in ("tanh", "relu"):
            raise ValueError(f"activation must be 'tanh' or 'relu', got {activation!r}")
        self.sizes, self.learners, self.activation = list(sizes), learners, activation
        for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
            self.register_parameter(f"weight_{i}", nn.Parameter(torch.zeros(learners, n_out, n_in, device=device)))
            self.register_parameter(f"bias_{i}", nn.Parameter(torch.zeros(learners, n_out, device=device)))

    @property
    def n_layers(self) -> int:
        return len(self.sizes) - 1

    def forward(self, x: Tensor) -> Tensor:
        flat = x.reshape(x.shape[0], -1, x.shape[-1])
        for i in range(self.n_layers):
            weight, bias = getattr(self, f"weight_{i}"), getattr(self, f"bias_{i}")
            flat = torch.baddbmm(bias.unsqueeze(1), flat, weight.transpose(1, 2))
            if i < self.n_layers - 1:
                flat = torch.tanh(flat) if self.activation == "tanh" else torch.relu(flat)
        return flat.reshape(*x.shape[:-1], self.sizes[-1])

    def extra_repr(self) -> str:
        return f"learners={self.learners}, layers={'-'.join(map(str, self.sizes))}, activation={self.activation!r}"


class NetworkPolicyAgent(Agent):
    """The deterministic policies of ``L`` trained SB3 models as one batched network, for evaluation and checkpoints.

    SB3 trains (:mod:`fuzzytorch.training.sb3` copies each model's policy layers into learner ``k``); this agent
    only acts greedily, as SB3's ``predict(obs, deterministic=True)`` does: the observation in float32, the policy
    network, then the action clipped to ``[-max_steer, max_steer]`` (PPO) or ``max_steer · tanh`` (SAC).  (The env
    also clips observations to its bounds; inside the arena they never bind.)  Its ``act`` is its greedy action
    and it has nothing to ``learn``: it is not meant for the engine.

    State: ``network.weight_i``, ``network.bias_i`` ``(L, …)``; they are the controller.

    Args:
        cfg: a :class:`PPOConfig` or :class:`SACConfig`.
        learners, max_steer: ``L`` and the role's steering limit; the other arguments of the builder protocol
            (keys, episodes, dtype, stream) are not used: the network is float32 as in SB3.
    """

    learns = True
    controller_prefixes = ("network.",)

    def __init__(self, cfg: PPOConfig | SACConfig, learners: int, keys: Tensor, max_steer: float, episodes: int,
                 dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu",
                 stream: int = rng.EXPLORATION) -> None:
        super().__init__(learners)
        self.cfg, self.max_steer = cfg, max_steer
        self.network = BatchedMLP([4, *cfg.net_arch, 1], learners, cfg.activation, device)

    def set_learner(self, k: int, layers: list[nn.Linear]) -> None:
        """Learner ``k``'s policy := the linear layers of an SB3 policy network, input first."""
        if len(layers) != self.network.n_layers:
            raise ValueError(f"expected {self.network.n_layers} linear layers, got {len(layers)}")
        with torch.no_grad():
            for i, layer in enumerate(layers):
                getattr(self.network, f"weight_{i}")[k].copy_(layer.weight)
                getattr(self.network, f"bias_{i}")[k].copy_(layer.bias)

    def greedy(self, state: State, obs: Tensor) -> Tensor:
        y = torch.func.functional_call(self.network, sub(state, "network"), (obs.to(torch.float32),)).squeeze(-1)
        action = self.max_steer * torch.tanh(y) if self.cfg.squash else y.clamp(-self.max_steer, self.max_steer)
        return action.to(obs.dtype)

    def act(self, state: State, obs: Tensor, steps: Tensor) -> Tensor:
        return self.greedy(state, obs)


def check_sb3_run(cfg: Any) -> str:
    """The learning role of an SB3 run (a ``Config``), or a ValueError saying why SB3 cannot run it (the
    configuration calls it at composition)."""
    if cfg.game.learners == "both":
        raise ValueError(f"method={cfg.method.name} trains one role against the classical opponent "
                         f"(Stable-Baselines3 has no two-learner game here): set game.learners=pursuer or evader")
    if cfg.train.stop_after is not None or cfg.resume:
        raise ValueError(f"method={cfg.method.name} runs cannot be paused or resumed (train.stop_after, resume): "
                         f"SB3's optimiser and replay buffer are not in the checkpoint")
    return cfg.game.learners
