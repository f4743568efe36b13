"""The fuzzy actor–critic that QLFIS, FACL, RGFACL and Dai share, written once.

Each of them is a fuzzy actor, QLFIS's FLC (a zero-order TSK on the game's observations, eqs. (32)–(33)),
explored by Gaussian noise and moved along the signal of eq. (31), and a critic moved by a TD error, with
learning rates that fall linearly over the episodes (eqs. (38)–(39)).  Per tick, for every learner at once::

    u_c = u(s_t) + n(0, σ_n)                                        exploration (§5)
    Δ = r_{t+1} + γ X(s_{t+1}) − X(s_t),  X(s_{t+1}) = 0 at capture   (:meth:`FuzzyActorCritic.td_target`)
    critic:  the method's own (Q(s, a) fuzzy, V(s) fuzzy, Q(s, a) a network)
    actor:   φ ← φ + ξ · Δ (u_c − u)/σ_n · ∂u/∂φ                      eq. (31) (:func:`exploration_signal`)

This module owns the schema of the shared hyper-parameters (:class:`FuzzyActorCriticConfig`), the inputs and the
actor they build (:func:`agent_inputs`, :func:`build_fuzzy_actor`), the per-learner buffers, the schedules
(:func:`episode_schedules`), the exploring action, the terminal handling of the TD error and the actor's step;
each method's file keeps only its critic and what its actor's signal adds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from fuzzytorch import rng
from fuzzytorch._checks import check_choice, check_range
from fuzzytorch.agents.base import Agent, State, Transition, sub
from fuzzytorch.agents.inputs import FuzzyInputs, even_sets, fuzzy_inputs
from fuzzytorch.nn import TSK
from fuzzytorch.optim import td_lambda


@dataclass
class FuzzyActorCriticConfig:
    """The hyper-parameters every fuzzy actor–critic has; the defaults are the QLFIS paper's §6.2 (and, where it is
    silent, QLFIS's faithful reading).  A method's schema extends it (``name`` is the method's).

    Attributes:
        gamma: discount γ (§6.2: 0.95).
        critic_lr_start, critic_lr_end: the critic's rate η, linear in the episode from start to end (eq. (38):
            0.1 to 0.01).
        actor_lr_start, actor_lr_end: the actor's rate ξ, likewise (eq. (39): 0.01 to 0.001).
        exploration_std: σ_n of the Gaussian exploration noise (§6.2: 0.08).
        exploration_decay: "none" (QLFIS) or "inverse_episode" (σ_n / i, Dai et al.'s schedule in §6.3).
        lr_decay: null (the linear schedules of eqs. (38)–(39)), or a factor in (0, 1]: both rates are
            ``*_lr_start × lr_decay^(i−1)`` in episode ``i`` (the ``_end`` values unused; Awheda & Schwartz's
            multi-pursuer code: 0.999 a game).
        exploration_std_decay: null (``exploration_decay`` decides), or a factor in (0, 1]: σ_n is
            ``exploration_std × exploration_std_decay^(i−1)`` in episode ``i`` (their code: 0.99 a game).
        n_mfs: Gaussian sets per input (3: N, Z, P), or one count per input (a list, in the order of the inputs) where
            the inputs come from the game's observation space (``method.inputs`` or the game's choice).
        bootstrap_on_truncation: at the 60 s time limit, bootstrap from the next state's value (the limit is not a
            terminal state of the game); False treats it as terminal.
        tune_inputs: tune the sets' centres and widths as well as the consequents (the paper tunes both).
        delta_range, delta_dot_range: initial centres at (−r, 0, r) for δ (rad) and δ̇ (rad/s) (the two-car game's
            observations ``delta`` and ``delta_dot``; other games ignore them).
        mf_overlap: initial width σ as a fraction of the spacing between centres (0.75: σ = 0.75 for δ).
        initial_consequents: initial value of every actor consequent (0: the learner knows nothing).
    """

    name: str = ""
    gamma: float = 0.95
    critic_lr_start: float = 0.1
    critic_lr_end: float = 0.01
    actor_lr_start: float = 0.01
    actor_lr_end: float = 0.001
    exploration_std: float = 0.08
    exploration_decay: str = "none"
    lr_decay: float | None = None
    exploration_std_decay: float | None = None
    n_mfs: Any = 3  # int, or list[int] one per input
    bootstrap_on_truncation: bool = True
    tune_inputs: bool = True
    delta_range: float = 1.0
    delta_dot_range: float = 2.0
    mf_overlap: float = 0.75
    initial_consequents: float = 0.0

    def __post_init__(self) -> None:
        p = "method"
        check_range(p, "gamma", self.gamma, 0, 1, low_open=True)
        for name in ("critic_lr_start", "critic_lr_end", "actor_lr_start", "actor_lr_end"):
            check_range(p, name, getattr(self, name), 0, None)
        check_range(p, "exploration_std", self.exploration_std, 0, None, low_open=True)
        check_choice(p, "exploration_decay", self.exploration_decay, ("none", "inverse_episode"))
        for name in ("lr_decay", "exploration_std_decay"):
            if getattr(self, name) is not None:
                check_range(p, name, getattr(self, name), 0.0, 1.0, low_open=True)
        if isinstance(self.n_mfs, int):
            check_range(p, "n_mfs", self.n_mfs, 2, 9)
        elif not (isinstance(self.n_mfs, list | tuple) and self.n_mfs and all(
                isinstance(m, int) and not isinstance(m, bool) and 2 <= m <= 9 for m in self.n_mfs)):
            raise ValueError(f"method.n_mfs must be an integer in [2, 9] or a list of them (one per input), got "
                             f"{self.n_mfs!r}")
        else:
            self.n_mfs = [int(m) for m in self.n_mfs]
        for name in ("delta_range", "delta_dot_range", "mf_overlap"):
            check_range(p, name, getattr(self, name), 0, None, low_open=True)


def check_observed(inputs: Sequence[str] | None, ranges: Mapping[str, Sequence[float]]) -> None:
    """The checks of a schema's ``inputs`` (observation names, or None) and ``ranges`` (``{name: [low, high]}``)."""
    for name, span in dict(ranges).items():
        if len(span) != 2 or not float(span[0]) < float(span[1]):
            raise ValueError(f"method.ranges.{name} must be [low, high] with low < high, got {list(span)}")
    if inputs is not None and not list(inputs):
        raise ValueError("method.inputs must name at least one observation (or be null: the game's default)")


# ---------------------------------------------------------------------------------------------------- the inputs
def symmetric_sets(n_mfs: int, half_range: float, overlap: float) -> tuple[Tensor, Tensor]:
    """``n_mfs`` Gaussian sets over ``[−half_range, half_range]`` (:func:`~fuzzytorch.agents.inputs.even_sets`)."""
    return even_sets(-half_range, half_range, n_mfs, overlap)


def distance_sets(n_mfs: int, distance_range: float, overlap: float) -> tuple[Tensor, Tensor]:
    """``n_mfs`` Gaussian sets over the distance ``D`` in ``[0, distance_range]``: centres evenly spaced from 0 to
    ``distance_range`` (near … far), widths as for δ and δ̇ (``overlap`` × the spacing)."""
    return even_sets(0.0, distance_range, n_mfs, overlap)


def state_sets(cfg: FuzzyActorCriticConfig, distance_range: float | None = None) -> tuple[list, list, list[str]]:
    """The initial sets of the state inputs, ``(centres, widths, names)`` per input: δ and δ̇, and with
    ``distance_range`` the distance ``D`` (:func:`distance_sets`, §8's future work) — the inputs that the actor
    and the critic share on the two-car game when no :class:`~fuzzytorch.agents.inputs.FuzzyInputs` are given."""
    uniform_mfs(cfg, "the two-car game's inputs (delta, delta_dot[, D])")
    inputs = [("delta", symmetric_sets(cfg.n_mfs, cfg.delta_range, cfg.mf_overlap)),
              ("delta_dot", symmetric_sets(cfg.n_mfs, cfg.delta_dot_range, cfg.mf_overlap))]
    if distance_range is not None:
        inputs.append(("D", distance_sets(cfg.n_mfs, distance_range, cfg.mf_overlap)))
    return [c for _, (c, _) in inputs], [s for _, (_, s) in inputs], [name for name, _ in inputs]


def uniform_mfs(cfg: FuzzyActorCriticConfig, where: str) -> int:
    """``cfg.n_mfs`` where every input needs one count (``where`` names them); a list is refused."""
    if not isinstance(cfg.n_mfs, int):
        raise ValueError(f"method.n_mfs={list(cfg.n_mfs)}: one count per input is FACL's and RGFACL's (and QLFIS's "
                         f"with critic_inputs=state), on a game's "
                         f"observation inputs; {where} take one integer")
    return cfg.n_mfs


def paper_inputs(cfg: FuzzyActorCriticConfig, distance_range: float | None = None) -> FuzzyInputs:
    """The two-car game's inputs when none are given: observations 0, 1 (and 2, ``D``) with :func:`state_sets`;
    the mirror flips δ and δ̇, not ``D``."""
    centers, sigmas, names = state_sets(cfg, distance_range)
    return FuzzyInputs(tuple(names), tuple(range(len(names))), torch.stack(centers), torch.stack(sigmas),
                       mirrored=(True, True, False)[:len(names)])


def configured_inputs(cfg, space, names: tuple[str, ...], mirrored: tuple[bool, ...] | None) -> FuzzyInputs:
    """The inputs of a fuzzy method on a game's observation ``space``: the observations ``cfg.inputs`` (default:
    ``names``, the game's choice), ``cfg.n_mfs`` sets on each over the space's ranges, or ``cfg.ranges`` (and, on
    the two-car game, ``delta_range``/``delta_dot_range``), widths ``cfg.mf_overlap`` × the spacing."""
    legacy = {"delta": cfg.delta_range, "delta_dot": cfg.delta_dot_range}
    ranges = {name: (-r, r) for name, r in legacy.items() if name in space.names}
    ranges.update({name: tuple(span) for name, span in cfg.ranges.items()})
    chosen = tuple(cfg.inputs) if cfg.inputs is not None else names
    return fuzzy_inputs(space, chosen, cfg.n_mfs, cfg.mf_overlap, ranges, mirrored)


def agent_inputs(cfg: FuzzyActorCriticConfig, inputs: FuzzyInputs | None, distance_range: float | None
                 ) -> FuzzyInputs:
    """``inputs``, or the two-car game's (:func:`paper_inputs`); a mirror-symmetric method needs the flags."""
    inputs = paper_inputs(cfg, distance_range) if inputs is None else inputs
    if getattr(cfg, "symmetry", "none") != "none" and inputs.mirrored is None:
        raise ValueError(f"method.symmetry={cfg.symmetry} needs a game with a mirror symmetry; this game has none: "
                         "set method.symmetry=none")
    return inputs


def build_fuzzy_actor(cfg: FuzzyActorCriticConfig, learners: int, dtype: torch.dtype, device: torch.device | str,
                      output_name: str = "u", distance_range: float | None = None,
                      inputs: FuzzyInputs | None = None) -> TSK:
    """The FLC of §5.1: zero-order TSK on ``inputs`` (default: (δ, δ̇), with ``distance_range`` also the distance
    ``D``, :func:`paper_inputs`), their sets (``n_mfs`` per input, or the inputs' own counts), consequents all
    ``initial_consequents``."""
    inputs = paper_inputs(cfg, distance_range) if inputs is None else inputs
    n = len(inputs.names)
    return TSK(
        n, 1, inputs.n_mfs, learners=learners, centers=inputs.centers, sigmas=inputs.sigmas,
        consequents=torch.full((math.prod(inputs.counts), 1), cfg.initial_consequents, dtype=torch.float64),
        input_names=list(inputs.names), output_names=[output_name], dtype=dtype, device=device,
    )


# ---------------------------------------------------------------------------------------------- the pure functions
def episode_schedules(cfg: FuzzyActorCriticConfig, state: State, mask: Tensor, episode: Tensor, episodes: int
                      ) -> State:
    """``state`` with the learning rates and the exploration noise of the learners in ``mask`` (bool ``(L,)``) set
    for their episode ``episode`` (``(L,)``, 1-based) of ``episodes``: ``critic_lr`` by eq. (38), ``actor_lr`` by
    eq. (39), ``noise_std`` by ``cfg.exploration_decay`` — or, where ``cfg.lr_decay`` / ``cfg.exploration_std_decay``
    is given, geometrically: the start × the factor ``^(episode − 1)``."""
    progress = (episode.to(state["critic_lr"].dtype) / episodes).clamp(max=1.0)  # a grown budget holds the end
    eta = cfg.critic_lr_start - (cfg.critic_lr_start - cfg.critic_lr_end) * progress  # eq. (38)
    xi = cfg.actor_lr_start - (cfg.actor_lr_start - cfg.actor_lr_end) * progress  # eq. (39)
    new = dict(state)
    new["critic_lr"] = torch.where(mask, eta, state["critic_lr"])
    new["actor_lr"] = torch.where(mask, xi, state["actor_lr"])
    if cfg.exploration_decay == "inverse_episode":
        std = cfg.exploration_std / episode.to(state["noise_std"].dtype)
        new["noise_std"] = torch.where(mask, std, state["noise_std"])
    steps = (episode - 1).to(state["critic_lr"].dtype)
    geometric = {"critic_lr": (cfg.critic_lr_start, cfg.lr_decay), "actor_lr": (cfg.actor_lr_start, cfg.lr_decay),
                 "noise_std": (cfg.exploration_std, cfg.exploration_std_decay)}
    for name, (start, factor) in geometric.items():
        if factor is not None:
            new[name] = torch.where(mask, start * factor ** steps, state[name])
    return new


def exploration_signal(error: Tensor, explored: Tensor, u: Tensor, noise_std: Tensor, sign: bool = False) -> Tensor:
    """The actor's signal of eq. (31), ``Δ (u_c − u) / σ_n``, or with ``sign`` FACL's ``sign(Δ (u_c − u))``; every
    argument ``(L,)`` (``error`` the Δ the method chose, ``explored`` its ``u_c``)."""
    if sign:
        return torch.sign(error * (explored - u))
    return error * (explored - u) / noise_std


def _same_inputs(a: FuzzyInputs, b: FuzzyInputs) -> bool:
    """Whether two agents' inputs see the same observations with the same sets (what stacking needs)."""
    fields = ("names", "index", "mirrored", "counts", "angles")
    return all(getattr(a, f) == getattr(b, f) for f in fields) and torch.equal(a.centers, b.centers) and \
        torch.equal(a.sigmas, b.sigmas)


class FuzzyActorCritic(Agent):
    """Base class of the fuzzy actor–critics: the fuzzy actor, its exploration and its step; a subclass builds the
    critic (:meth:`build_critic`) and writes :meth:`learn` from :meth:`td_target`, :meth:`updating` and
    :meth:`actor_step`.

    State (``self.state()``): ``actor.*`` and ``critic.*`` (the two systems' parameters), ``critic_lr`` and
    ``actor_lr`` (η and ξ, set at each episode start), ``noise_std`` (σ_n) and ``keys`` (the learners' random
    keys), each ``(L, …)``, and what a subclass adds.

    Args:
        cfg: hyper-parameters (a :class:`FuzzyActorCriticConfig`).
        learners: number of learners ``L``.
        keys: per-learner random keys ``(L,)`` (:func:`fuzzytorch.rng.learner_keys`).
        max_steer: the role's action bound: actions in ``[-max_steer, max_steer]``.
        episodes: the "Max. Episodes" of eqs. (38)–(39); from that episode on, η and ξ keep their end values.
        stream: the random stream of the exploration noise (differs per role).
        distance_range: if given (and ``inputs`` not), the actor and the critic also see the distance ``D``
            (observation index 2), with ``n_mfs`` sets over ``[0, distance_range]`` (:func:`distance_sets`): §8's
            "position as an input".
        inputs: the observations the actor (and a fuzzy critic) see and their initial sets
            (:func:`~fuzzytorch.agents.inputs.fuzzy_inputs` of the game's observation space); default: the
            two-car game's (δ, δ̇) with the paper's sets (:func:`paper_inputs`).

    Shape:
        - ``act``: observations ``(L, n_obs)`` -> actions ``(L,)``; ``greedy``: ``(L, *, n_obs)`` -> ``(L, *)``.
    """

    learns = True

    def __init__(self, cfg: FuzzyActorCriticConfig, learners: int, keys: Tensor, max_steer: float, episodes: int,
                 dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu",
                 stream: int = rng.EXPLORATION, distance_range: float | None = None,
                 inputs: FuzzyInputs | None = None) -> None:
        super().__init__(learners)
        self.cfg = cfg
        self.episodes = episodes
        self.stream = stream
        self.max_steer = max_steer
        self.inputs = agent_inputs(cfg, inputs, distance_range)
        self.actor = build_fuzzy_actor(cfg, learners, dtype, device, inputs=self.inputs)
        self.critic = self.build_critic(keys, dtype, device)
        self.actor_trained = TSK.PARAMETERS if cfg.tune_inputs else ("consequents",)
        self.critic_trained = self.critic_parameters()
        zeros = torch.zeros(learners, dtype=dtype, device=device)
        self.register_buffer("keys", keys.to(device=device, dtype=torch.int64).view(learners).clone())
        self.register_buffer("noise_std", torch.full_like(zeros, cfg.exploration_std))  # σ_n
        self.register_buffer("critic_lr", zeros.clone())  # η, eq. (38)
        self.register_buffer("actor_lr", zeros.clone())  # ξ, eq. (39)

    def build_critic(self, keys: Tensor, dtype: torch.dtype, device: torch.device | str) -> nn.Module:
        """The critic for ``self.learners`` learners (called once ``cfg``, ``inputs``, ``stream`` and ``max_steer``
        are set; ``keys`` for a critic drawn at random)."""
        raise NotImplementedError

    def critic_parameters(self) -> tuple[str, ...]:
        """The names of the critic's tuned parameters: a fuzzy critic's are the actor's (centres, widths and
        consequents with ``tune_inputs``, else the consequents)."""
        return self.actor_trained

    def stacked(self, agents: Sequence[Agent]) -> FuzzyActorCritic | None:
        """A shell of this class for the ``len(agents) · L`` lanes of ``agents`` side by side
        (:meth:`~fuzzytorch.agents.base.Agent.stacked`), where every one is of this class with the same settings,
        inputs and learner count (None otherwise; a subclass whose inputs are not the game's says None itself, as
        Dai's); its ``stream`` is an int64 tensor of one stream per lane, each its own agent's."""
        same = all(type(a) is type(self) and a.cfg == self.cfg and a.learners == self.learners
                   and a.max_steer == self.max_steer and a.episodes == self.episodes
                   and _same_inputs(a.inputs, self.inputs) and isinstance(a.stream, int) for a in agents)
        if not same:
            return None
        lanes = len(agents) * self.learners
        shell = type(self)(self.cfg, lanes, self.keys.repeat(len(agents)), self.max_steer, self.episodes,
                           dtype=self.noise_std.dtype, device=self.keys.device, stream=self.stream,
                           inputs=self.inputs)
        shell.stream = torch.tensor([a.stream for a in agents], dtype=torch.int64,
                                    device=self.keys.device).repeat_interleave(self.learners)
        return shell

    # ------------------------------------------------------------------ the actor
    def u(self, state: State, obs: Tensor) -> Tensor:
        """The actor's action ``u(s)`` (eq. (33)) for observations ``(L, *, n_obs)``: the layer's check-free
        output (no host sync; the game's observations are finite)."""
        return self.actor.output(self.inputs(obs), sub(state, "actor")).squeeze(-1)

    def actor_output_and_gradients(self, state: State, obs: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """``u`` ``(L,)`` and ``∂u/∂φ`` of the actor's parameters (eqs. (25), (28), (29))."""
        return self.actor.output_and_gradients(self.inputs(obs), sub(state, "actor"))

    # ------------------------------------------------------------------ the steps a learn is made of
    def terminal(self, t: Transition) -> Tensor:
        """Bool ``(L,)``: where the next state's value is 0 in the TD error (capture; and the time limit with
        ``bootstrap_on_truncation=False``)."""
        return t.terminated if self.cfg.bootstrap_on_truncation else t.terminated | t.truncated

    def td_target(self, t: Transition, next_value: Tensor) -> Tensor:
        """``r_{t+1} + γ X(s_{t+1})`` with ``X(s_{t+1}) = 0`` where :meth:`terminal` (the TD error of eq. (5) is this
        minus the critic's value at ``s_t``)."""
        return t.reward + self.cfg.gamma * torch.where(self.terminal(t), torch.zeros_like(next_value), next_value)

    @staticmethod
    def updating(t: Transition, td_error: Tensor) -> Tensor:
        """Bool ``(L,)``: the learners that learn from this tick, active ones whose TD error is finite (a non-finite
        TD error is reported, never applied)."""
        return t.active & torch.isfinite(td_error)

    def actor_step(self, state: State, grads: Mapping[str, Tensor], signal: Tensor, update: Tensor) -> State:
        """The actor's parameters after ``φ ← φ + ξ · signal · ∂u/∂φ`` (eq. (31), no trace) for the learners in
        ``update``, along ``grads`` of the tuned parameters."""
        actor, _ = td_lambda(sub(state, "actor"), {k: grads[k] for k in self.actor_trained}, signal,
                             state["actor_lr"], 0.0, active=update)
        return actor

    # ------------------------------------------------------------------ the protocol
    def begin_episode(self, state: State, mask: Tensor, episode: Tensor) -> State:
        return episode_schedules(self.cfg, state, mask, episode, self.episodes)  # η, ξ: eqs. (38), (39); σ_n

    def act(self, state: State, obs: Tensor, steps: Tensor) -> Tensor:
        u = self.u(state, obs)
        return u + state["noise_std"] * rng.normal(state["keys"], self.stream, steps, u.dtype)  # u + n(0, σ_n)

    def greedy(self, state: State, obs: Tensor) -> Tensor:
        return self.u(state, obs)
