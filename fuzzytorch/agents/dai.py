"""Dai, Li & Rad (2005), the paper's ref. [19], as compared in §6.3: QLFIS with a neural network for the critic.

The actor is QLFIS's fuzzy controller (:func:`fuzzytorch.agents.actor_critic.build_fuzzy_actor`), initialised and tuned
the same way (eq. (31)); the critic that estimates Q(s, a) is a 7-21-1 network instead of a fuzzy system, tuned by
the same TD(λ) (eqs. (5), (6), (30)) with the same γ, λ and η schedule (eq. (38)).  The exploration noise is
σ_n = 0.1 / i (§6.3).  Only the critic differs, so :class:`DaiAgent` overrides QLFIS's critic and nothing else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from fuzzytorch import rng
from fuzzytorch._checks import check_choice, check_range
from fuzzytorch.agents.base import State, sub
from fuzzytorch.agents.qlfis import QLFISAgent, QLFISOptions

FEATURES = ("delta", "delta_dot", "u", "sin_delta", "cos_delta", "delta_u", "delta_dot_u")


@dataclass
class DaiConfig(QLFISOptions):
    """Hyper-parameters of the Dai et al. baseline; those shared with QLFIS keep QLFIS's meaning and defaults.

    §6.3: "the same values for the parameters of the NN [...] 7-21-1 nodes.  The RL parameters and the initial
    values of the input and the output parameters of the FLC are all chosen to be the same as those chosen in the
    proposed QLFIS.  We choose σ_n = 0.1, which decreases each episode by 1/i".

    The critic's seven inputs are not listed in the paper.  It sees the same information as QLFIS's fuzzy critic,
    (δ, δ̇, u), and no more (the distance or the headings would give the network knowledge the fuzzy critic lacks,
    and the comparison would no longer isolate the approximator).  The seven are (:data:`FEATURES`): δ/π,
    δ̇/delta_dot_scale and u/u_max, each about [−1, 1]; sin δ and cos δ, continuous where δ wraps at ±π; and the
    products (δ/π)(u/u_max) and (δ̇/delta_dot_scale)(u/u_max), the interactions through which the value of a
    steering angle depends on the state.

    Attributes:
        (QLFIS's): γ, λ, η and ξ and their schedules, the actor's sets and initial consequents, and the departures
            from the printed method: :class:`~fuzzytorch.agents.qlfis.QLFISOptions` (η of eq. (38) now tunes the
            network; ``symmetry`` "none" or "actor": the network has no mirror rules).
        exploration_std, exploration_decay: σ_n = 0.1, divided by the episode i ("inverse_episode").
        hidden_units: the hidden layer (21).
        activation: of the hidden layer: "sigmoid" (the logistic unit of the 7-21-1 networks of the time) or
            "tanh".  The output unit is linear.
        init_std: the initial weights are N(0, init_std²) from the learner's key (biases start at 0), so
            Q ≈ 0 at first, as the fuzzy critic's K = 0.
        delta_dot_scale: δ̇ (rad/s) is divided by this before it enters the network.
    """

    name: str = "dai"
    exploration_std: float = 0.1
    exploration_decay: str = "inverse_episode"
    hidden_units: int = 21
    activation: str = "sigmoid"
    init_std: float = 0.1
    delta_dot_scale: float = 2.0

    def __post_init__(self) -> None:
        super().__post_init__()
        p = "method"
        check_choice(p, "symmetry", self.symmetry, ("none", "actor"))  # the network critic has no mirror rules
        check_range(p, "hidden_units", self.hidden_units, 1, 10_000)
        check_choice(p, "activation", self.activation, ("sigmoid", "tanh"))
        check_range(p, "init_std", self.init_std, 0, None)
        check_range(p, "delta_dot_scale", self.delta_dot_scale, 0, None, low_open=True)


class QNetwork(nn.Module):
    """``L`` independent ``in_features``-``hidden``-1 networks: ``Q = w₂ · act(W₁ x + b₁) + b₂`` for each learner.

    Args:
        in_features, hidden: layer sizes (7, 21 for Dai et al.).
        learners: ``L``.
        keys: per-learner random keys ``(L,)``; learner ``k``'s initial weights depend on its key only.
        stream: the random stream of the initial weights.
        init_std: standard deviation of the initial weights (the biases start at 0).
        activation: "sigmoid" or "tanh".

    Shape:
        - Input: ``(L, *, in_features)``.  Output: ``(L, *)``.

    Examples::

        >>> net = QNetwork(7, 21, learners=3, keys=rng.learner_keys(0, 3), stream=rng.CRITIC_INIT)
        >>> net(torch.zeros(3, 5, 7, dtype=torch.float64)).shape
        torch.Size([3, 5])
    """

    def __init__(self, in_features: int, hidden: int, learners: int, keys: Tensor, stream: int,
                 init_std: float = 0.1, activation: str = "sigmoid", dtype: torch.dtype = torch.float64,
                 device: torch.device | str = "cpu") -> None:
        super().__init__()
        self.in_features, self.hidden, self.learners = in_features, hidden, learners
        self.stream, self.init_std, self.activation = stream, init_std, activation
        self.register_buffer("keys", keys.to(device=device, dtype=torch.int64).view(learners), persistent=False)
        kw = {"dtype": dtype, "device": device}
        self.hidden_weight = nn.Parameter(torch.empty(learners, hidden, in_features, **kw))
        self.hidden_bias = nn.Parameter(torch.empty(learners, hidden, **kw))
        self.output_weight = nn.Parameter(torch.empty(learners, hidden, **kw))
        self.output_bias = nn.Parameter(torch.empty(learners, 1, **kw))  # (L, 1): every parameter is (L, …)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Weights N(0, init_std²) drawn from each learner's key, counter = the weight's flat index; biases 0."""
        n_hidden = self.hidden * self.in_features
        counter = torch.arange(n_hidden + self.hidden, device=self.keys.device).view(1, -1)
        draws = rng.normal(self.keys.view(-1, 1), self.stream, counter, self.hidden_weight.dtype) * self.init_std
        with torch.no_grad():
            self.hidden_weight.copy_(draws[:, :n_hidden].view_as(self.hidden_weight))
            self.output_weight.copy_(draws[:, n_hidden:])
            self.hidden_bias.zero_()
            self.output_bias.zero_()

    def forward(self, x: Tensor) -> Tensor:
        if x.shape[0] != self.learners or x.shape[-1] != self.in_features:
            raise ValueError(f"expected input of shape (L={self.learners}, *, {self.in_features}), "
                             f"got {tuple(x.shape)}")
        params = {name: getattr(self, name) for name, _ in self.named_parameters()}
        _, q = self._layers(x.reshape(self.learners, -1, self.in_features), params)
        return q.reshape(x.shape[:-1])

    def _layers(self, flat: Tensor, params: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """The hidden units ``act(W₁ x + b₁)`` ``(L, N, hidden)`` and ``Q`` ``(L, N)`` for inputs ``(L, N, in)``.

        Elementwise products summed rather than ``L`` batched matrix products of one row each: compiled, they fuse
        into the tick's loops instead of calling a matrix kernel per learner."""
        pre = params["hidden_bias"].unsqueeze(1) + (flat.unsqueeze(-2) * params["hidden_weight"].unsqueeze(1)).sum(-1)
        h = torch.sigmoid(pre) if self.activation == "sigmoid" else torch.tanh(pre)
        return h, (h * params["output_weight"].unsqueeze(1)).sum(-1) + params["output_bias"]

    def output_and_gradients(self, x: Tensor, params: dict[str, Tensor] | None = None
                             ) -> tuple[Tensor, dict[str, Tensor]]:
        """``Q`` ``(L,)`` for inputs ``(L, in_features)`` and each learner's ``∂Q/∂φ``, in closed form:
        ``∂Q/∂b₂ = 1``, ``∂Q/∂w₂ = h``, ``∂Q/∂b₁ = w₂ act'(·)`` and ``∂Q/∂W₁ = (∂Q/∂b₁) xᵀ``, with
        ``act' = h (1 − h)`` (sigmoid) or ``1 − h²`` (tanh)."""
        params = dict(self.named_parameters()) if params is None else params
        h, q = self._layers(x.unsqueeze(1), params)
        h = h.squeeze(1)
        slope = h * (1 - h) if self.activation == "sigmoid" else 1 - h * h
        d_hidden = params["output_weight"] * slope
        grads = {"hidden_weight": d_hidden.unsqueeze(-1) * x.unsqueeze(1), "hidden_bias": d_hidden,
                 "output_weight": h, "output_bias": torch.ones_like(params["output_bias"])}
        return q.squeeze(1), grads

    def extra_repr(self) -> str:
        return (f"learners={self.learners}, layers={self.in_features}-{self.hidden}-1, "
                f"activation={self.activation!r}")


class DaiAgent(QLFISAgent):
    """QLFIS with the 7-21-1 network critic of Dai et al. (2005); the protocol and the actor are QLFIS's.

    Args: as :class:`~fuzzytorch.agents.qlfis.QLFISAgent` (``cfg`` a :class:`DaiConfig`); the critic's initial
    weights come from ``keys`` on the role's :data:`fuzzytorch.rng.CRITIC_INIT` stream
    (``rng.stream_for(stream, rng.CRITIC_INIT)``), counter = the weight's index.
    """

    def __init__(self, cfg: DaiConfig, learners: int, keys: Tensor, max_steer: float, episodes: int,
                 dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu",
                 stream: int = rng.EXPLORATION) -> None:
        # Dai's network sees its seven fixed features: no distance input, no inputs from an observation space
        super().__init__(cfg, learners, keys, max_steer, episodes, dtype, device, stream)

    def stacked(self, agents):
        """None: Dai's network sees fixed features, not a game's inputs, so its roles play role by role."""
        return None

    def build_critic(self, keys: Tensor, dtype: torch.dtype, device: torch.device | str) -> QNetwork:
        return QNetwork(len(FEATURES), self.cfg.hidden_units, self.learners, keys,
                        rng.stream_for(self.stream, rng.CRITIC_INIT), self.cfg.init_std, self.cfg.activation, dtype,
                        device)

    def critic_parameters(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.critic.named_parameters())

    def features(self, obs: Tensor, action: Tensor) -> Tensor:
        """The network's seven inputs (:data:`FEATURES`) for observations ``(*, 4)`` and actions ``(*)``."""
        delta = obs[..., 0]
        d = delta / math.pi
        dd = obs[..., 1] / self.cfg.delta_dot_scale
        u = action / self.max_steer
        return torch.stack((d, dd, u, torch.sin(delta), torch.cos(delta), d * u, dd * u), dim=-1)

    def critic_input(self, obs: Tensor, action: Tensor) -> Tensor:
        return self.features(obs, action)

    def q(self, state: State, obs: Tensor, action: Tensor) -> Tensor:
        return torch.func.functional_call(self.critic, sub(state, "critic"), (self.features(obs, action),))
