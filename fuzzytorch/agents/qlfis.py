"""QLFIS: the Q(λ)-learning fuzzy inference system of Desouky & Schwartz (2011), §5.

Actor: a fuzzy logic controller, a zero-order TSK on (δ, δ̇) (eqs. (32)–(33)).  Critic: a zero-order TSK that
approximates Q(s, a).  Per tick, for every learner at once:

    u = FLC(s_t);  u_c = u + n(0, σ_n)                                 exploration (§5)
    Δ = r_{t+1} + γ Q(s_{t+1}, FLC(s_{t+1})) − Q(s_t, a_t)              eq. (5), the greedy action for the max
    critic:  e ← γλ e + ∂Q/∂φ;  φ ← φ + η Δ e                          eqs. (6), (30)   (TDLambda)
    actor:   φ ← φ + ξ Δ (u_c − u)/σ_n ∂u/∂φ                           eq. (31)         (TDLambda, λ = 0)

with η and ξ decreasing linearly over the episodes (eqs. (38)–(39)).  The gradients are the closed forms that
the TSK layer owns (eqs. (25), (28), (29)); the traces and updates are :func:`fuzzytorch.optim.td_lambda`.  The
actor, its exploration and its step, the schedules and the TD error's terminal handling are the fuzzy
actor–critic's (:mod:`fuzzytorch.agents.actor_critic`); this file holds QLFIS's critic and its options.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor, nn

from fuzzytorch import rng
from fuzzytorch._checks import check_choice, check_range
from fuzzytorch.agents.actor_critic import (
    FuzzyActorCritic,
    FuzzyActorCriticConfig,
    check_observed,
    exploration_signal,
    symmetric_sets,
    uniform_mfs,
)
from fuzzytorch.agents.base import State, Transition, prefixed, sub
from fuzzytorch.agents.inputs import FuzzyInputs
from fuzzytorch.nn import TSK
from fuzzytorch.optim import Traces, td_lambda


@dataclass
class QLFISOptions(FuzzyActorCriticConfig):
    """What QLFIS and Dai share beyond :class:`~fuzzytorch.agents.actor_critic.FuzzyActorCriticConfig`: the
    critic's trace decay and the departures from the printed method (defaults: as printed; see
    ``docs/ablation.md`` for what each changes).

    Attributes:
        lam: trace decay λ of the critic's TD(λ) (§6.2: 0.9).
        actor_signal: the error that scales the actor's step in eq. (31): "td_error" (Δ of eq. (5), as printed)
            or "advantage": ``Q(s, a) − Q(s, FLC(s))``, the critic's estimate of how much better the explored
            action was than the controller's own (both at the applied, clipped, steering); "reward": ``r_{t+1}``;
            "value_td_error": ``r + γ Q(s', FLC(s')) − Q(s, FLC(s))``.
        actor_action: ``u_c`` in the actor's ``(u_c − u)/σ_n``: "exploring" (the noisy action, as printed) or
            "applied" (the action the car applied, clipped to the steering limit).
        actor_output: "linear" (eq. (33)) or "tanh": ``u = u_max tanh(FLC(s)/u_max)``, a squashed output that
            never leaves the steering limit (the chain rule adds ``1 − (u/u_max)²`` to ``∂u/∂φ``).
        bound_consequents: after each actor update, clip the actor's consequents to ``[−u_max, u_max]``.
        actor_warmup: episodes at the start in which the actor does not learn (ξ = 0), so that the critic first
            learns the value of the initial controller.
        symmetry: "none" (as printed), "actor" (after each update the actor is made odd, u(−δ, −δ̇) = −u(δ, δ̇))
            or "actor_critic" (the critic also even, Q(−δ, −δ̇, −a) = Q(δ, δ̇, a)): the game's mirror symmetry,
            imposed by projecting the parameters (:func:`mirror_symmetric`).
    """

    lam: float = 0.9
    actor_signal: str = "td_error"
    actor_action: str = "exploring"
    actor_output: str = "linear"
    bound_consequents: bool = False
    actor_warmup: int = 0
    symmetry: str = "none"

    def __post_init__(self) -> None:
        super().__post_init__()
        if getattr(self, "critic_inputs", "state_action") != "state":  # a state critic shares the actor's sets
            uniform_mfs(self, "QLFIS's and Dai's critics on (the inputs, the action)")
        p = "method"
        check_range(p, "lam", self.lam, 0, 1)
        check_choice(p, "actor_signal", self.actor_signal, ("td_error", "advantage", "reward", "value_td_error"))
        check_choice(p, "actor_action", self.actor_action, ("exploring", "applied"))
        check_choice(p, "actor_output", self.actor_output, ("linear", "tanh"))
        check_range(p, "actor_warmup", self.actor_warmup, 0, None)
        check_choice(p, "symmetry", self.symmetry, ("none", "actor", "actor_critic"))


@dataclass
class QLFISConfig(QLFISOptions):
    """QLFIS hyper-parameters; the defaults are the paper's §6.2 (and, where it is silent, the faithful reading).

    Attributes:
        (the fuzzy actor–critic's): γ, η and ξ and their schedules (eqs. (38)–(39)), σ_n, the sets and the initial
            consequents: :class:`~fuzzytorch.agents.actor_critic.FuzzyActorCriticConfig`.
        lam and the departures from the printed method: :class:`QLFISOptions`.
        critic_inputs: "state_action" (Q(s, a) on (δ, δ̇, a), 27 rules: the paper's "FIS approximates Q(s, a)")
            or "state" (a state-only critic on (δ, δ̇), 9 rules).
        action_mf_overlap: the initial width of the critic's action sets, whose centres span the steering limit,
            as a fraction of their spacing.
        inputs: the observations the actor and the critic see, by name (null: the game's default; on the two-car
            game (δ, δ̇), with ``game.distance_input`` also ``D``).
        ranges: ``{observation name: [low, high]}``: the span of the initial sets on that input, in place of the
            observation space's range (e.g. ``method.ranges={velocity: [-0.07, 0.07]}``).
    """

    name: str = "qlfis"
    critic_inputs: str = "state_action"
    action_mf_overlap: float = 0.7
    inputs: list[str] | None = None
    ranges: dict[str, list[float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        super().__post_init__()
        check_observed(self.inputs, self.ranges)
        check_choice("method", "critic_inputs", self.critic_inputs, ("state_action", "state"))
        check_range("method", "action_mf_overlap", self.action_mf_overlap, 0, None, low_open=True)


def mirror_symmetric(params: State, odd: bool = True, mirrored: tuple[bool, ...] | None = None,
                     counts: tuple[int, ...] | None = None) -> State:
    """The nearest mirror-symmetric grid TSK: odd, ``f(−x) = −f(x)`` (a controller), or even, ``f(−x) = f(x)``
    (a value), in the inputs flagged by ``mirrored`` (default: all; an input such as the distance ``D`` is not
    mirrored).  Each mirrored input's sets are mirrored about 0 (centres ``m_i = −m_{M−1−i}``, equal widths) and
    each rule's consequent is minus (odd) or equal to (even) its mirror rule's, the rule with the sets of the
    mirrored inputs reversed (sets ordered from negative to positive).  The game is mirror-symmetric, so
    (δ, δ̇) → (−δ, −δ̇) maps the best steering u to −u and leaves the value unchanged.  ``counts``: the sets of
    each input where they differ (a grid of ``prod(counts)`` rules; an input with fewer sets than the largest
    count has its last set repeated in the unused places, which stay so)."""
    out = dict(params)
    k = params["consequents"]
    c, s = params["antecedent.centers"], params["antecedent.sigmas"]
    n, m = c.shape[-2:]
    mirrored = (True,) * n if mirrored is None else tuple(mirrored)
    if len(mirrored) != n:
        raise ValueError(f"mirrored must flag each of the {n} inputs, got {len(mirrored)} flags")
    counts = (m,) * n if counts is None else tuple(counts)
    lead = k.dim() - 2  # (L, R, O): rules at dim lead
    grid = k.reshape(*k.shape[:lead], *counts, k.shape[-1])
    flipped = grid.flip([lead + i for i, f in enumerate(mirrored) if f]).reshape(k.shape)
    out["consequents"] = (k - flipped) / 2 if odd else (k + flipped) / 2
    # each input's own sets mirrored, the unused places (an input with fewer sets) repeating its last set; with
    # equal counts the same bits as mirroring the whole rows at once (x + (−1)·y is x − y), and compiled one kernel
    def mirror(t: Tensor, i: int, sign: float) -> Tensor:
        used = t[..., i, :counts[i]]
        row = (used + sign * used.flip(-1)) / 2
        return row if counts[i] == m else torch.cat([row, row[..., -1:].expand(*row.shape[:-1], m - counts[i])], -1)

    centers = torch.stack([mirror(c, i, -1.0) for i in range(n)], dim=-2)
    sigmas = torch.stack([mirror(s.abs(), i, 1.0) for i in range(n)], dim=-2)
    if not all(mirrored):  # keep the unmirrored inputs' sets (n is at most a handful: no tensor of flags)
        centers = torch.stack([centers[..., i, :] if f else c[..., i, :] for i, f in enumerate(mirrored)], dim=-2)
        sigmas = torch.stack([sigmas[..., i, :] if f else s[..., i, :] for i, f in enumerate(mirrored)], dim=-2)
    out["antecedent.centers"], out["antecedent.sigmas"] = centers, sigmas
    return out


class QLFISAgent(FuzzyActorCritic):
    """QLFIS for ``learners`` independent learners of one role (pursuer or evader).

    State (``self.state()``): the fuzzy actor–critic's (``actor.*``, ``critic.*``, ``critic_lr``, ``actor_lr``,
    ``noise_std``, ``keys``: :class:`~fuzzytorch.agents.actor_critic.FuzzyActorCritic`), ``critic_trace.*`` (the
    critic's eligibility traces, one per trained parameter) and ``episode_clipped`` (the episode's ticks whose
    exploring action was clipped, for diagnosis), each ``(L, …)``.

    Args: as :class:`~fuzzytorch.agents.actor_critic.FuzzyActorCritic` (``cfg`` a :class:`QLFISConfig`); the
    critic's action sets span ``[-max_steer, max_steer]``.
    """

    def __init__(self, cfg: QLFISConfig, learners: int, keys: Tensor, max_steer: float, episodes: int,
                 dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu",
                 stream: int = rng.EXPLORATION, distance_range: float | None = None,
                 inputs: FuzzyInputs | None = None) -> None:
        super().__init__(cfg, learners, keys, max_steer, episodes, dtype, device, stream, distance_range, inputs)
        # which inputs the mirror (s, a) → (−s, −a) flips: the game's flags (δ, δ̇ but not D), and the action
        mirrored = self.inputs.mirrored or (False,) * len(self.inputs.names)
        self.actor_mirror = mirrored
        self.critic_mirror = mirrored + (True,) * (self.critic.in_features - len(mirrored))
        self.critic_counts = self.inputs.counts + (cfg.n_mfs,) * (self.critic.in_features - len(mirrored))
        self.critic_trace = Traces((k, p) for k, p in self.critic.named_parameters() if k in self.critic_trained)
        self.register_buffer("episode_clipped", torch.zeros_like(self.actor_lr))  # ticks whose u_c was clipped

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        # checkpoints written before the clipped-tick counter existed load with a count of 0
        state_dict.setdefault(prefix + "episode_clipped", torch.zeros_like(self.episode_clipped))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def build_critic(self, keys: Tensor, dtype: torch.dtype, device: torch.device | str) -> nn.Module:
        """A zero-order TSK of ``Q`` on the actor's inputs and, with ``critic_inputs="state_action"``, the action
        (``n_mfs`` sets over the steering limit), consequents 0."""
        cfg, inputs = self.cfg, self.inputs
        centers, sigmas, names = list(inputs.centers), list(inputs.sigmas), list(inputs.names)
        if cfg.critic_inputs == "state_action":
            c_u, s_u = symmetric_sets(cfg.n_mfs, self.max_steer, cfg.action_mf_overlap)
            centers.append(c_u)
            sigmas.append(s_u)
            names.append("u")
        n_mfs = cfg.n_mfs if cfg.critic_inputs == "state_action" else inputs.n_mfs  # a state critic: the actor's
        return TSK(len(names), 1, n_mfs, learners=self.learners, centers=torch.stack(centers),
                   sigmas=torch.stack(sigmas), input_names=names, output_names=["Q"], dtype=dtype, device=device)

    # ------------------------------------------------------------------ the approximators
    def critic_input(self, obs: Tensor, action: Tensor) -> Tensor:
        """What the critic sees: (δ, δ̇, a) (``critic_inputs="state_action"``) or (δ, δ̇); D after δ̇ if seen."""
        x = self.inputs(obs)
        if self.cfg.critic_inputs == "state_action":
            x = torch.cat([x, action.unsqueeze(-1)], dim=-1)
        return x

    def u(self, state: State, obs: Tensor) -> Tensor:
        """The FLC's steering ``u = FLC(δ, δ̇)``, eq. (33), for observations ``(L, *, 4)`` (squashed to the steering
        limit with ``actor_output="tanh"``)."""
        return self._squash(super().u(state, obs))

    def _squash(self, y: Tensor) -> Tensor:
        return self.max_steer * torch.tanh(y / self.max_steer) if self.cfg.actor_output == "tanh" else y

    def actor_output_and_gradients(self, state: State, obs: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """``u`` ``(L,)`` and ``∂u/∂φ`` of the actor's parameters (eqs. (25), (28), (29), through the squashing)."""
        y, dy = super().actor_output_and_gradients(state, obs)
        if self.cfg.actor_output != "tanh":
            return y, dy
        u = self._squash(y)
        slope = 1 - (u / self.max_steer) ** 2  # d/dy of u_max tanh(y / u_max)
        return u, {k: g * slope.view(-1, *([1] * (g.dim() - 1))) for k, g in dy.items()}

    def q(self, state: State, obs: Tensor, action: Tensor) -> Tensor:
        """The critic's ``Q(s, a)`` for observations ``(L, *, 4)`` and actions ``(L, *)``."""
        return self.critic.output(self.critic_input(obs, action), sub(state, "critic")).squeeze(-1)

    # ------------------------------------------------------------------ the protocol
    def begin_episode(self, state: State, mask: Tensor, episode: Tensor) -> State:
        new = super().begin_episode(state, mask, episode)
        if self.cfg.actor_warmup:  # the actor learns from episode actor_warmup + 1 on
            new["actor_lr"] = torch.where(mask & (episode <= self.cfg.actor_warmup), torch.zeros_like(new["actor_lr"]),
                                          new["actor_lr"])
        new["episode_clipped"] = torch.where(mask, torch.zeros_like(state["episode_clipped"]), state["episode_clipped"])
        for name, trace in sub(state, "critic_trace").items():  # e_0 = 0 each episode, eq. (6)
            keep = mask.view(-1, *([1] * (trace.dim() - 1)))
            new[f"critic_trace.{name}"] = torch.where(keep, torch.zeros_like(trace), trace)
        return new

    def learn(self, state: State, t: Transition) -> tuple[State, Tensor]:
        cfg = self.cfg
        next_q = self.q(state, t.next_obs, self.u(state, t.next_obs))  # max_a Q(s', a) at the greedy action
        target = self.td_target(t, next_q)
        critic = sub(state, "critic")
        q, dq = self.critic.output_and_gradients(self.critic_input(t.obs, t.applied), critic)
        td_error = target - q  # eq. (5)
        update = self.updating(t, td_error)
        critic, traces = td_lambda(critic, {k: dq[k] for k in self.critic_trained}, td_error, state["critic_lr"],
                                   cfg.gamma * cfg.lam, traces=sub(state, "critic_trace"), active=update)  # (6), (30)
        u, du = self.actor_output_and_gradients(state, t.obs)
        if cfg.actor_signal == "td_error":
            error = td_error  # Δ, eq. (5)
        elif cfg.actor_signal == "reward":
            error = t.reward
        elif cfg.actor_signal == "value_td_error":
            error = target - self.q(state, t.obs, u.clamp(-self.max_steer, self.max_steer))
        else:  # the critic's advantage of the explored action over the controller's own
            greedy = u.clamp(-self.max_steer, self.max_steer)
            error = q - self.q(state, t.obs, greedy)
        explored = t.action if cfg.actor_action == "exploring" else t.applied
        actor = self.actor_step(state, du, exploration_signal(error, explored, u, state["noise_std"]), update)
        if cfg.bound_consequents:
            actor["consequents"] = actor["consequents"].clamp(-self.max_steer, self.max_steer)
        if cfg.symmetry != "none":
            actor = mirror_symmetric(actor, odd=True, mirrored=self.actor_mirror, counts=self.inputs.counts)
        if cfg.symmetry == "actor_critic":
            critic = mirror_symmetric(critic, odd=False, mirrored=self.critic_mirror, counts=self.critic_counts)
        clipped = state["episode_clipped"] + (t.active & (t.action != t.applied)).to(td_error.dtype)
        new = {**state, **prefixed(critic, "critic"), **prefixed(traces, "critic_trace"), **prefixed(actor, "actor"),
               "episode_clipped": clipped}
        return new, td_error

    def episode_statistics(self, state: State) -> State:
        """``clipped``: the ticks whose exploring action ``u_c`` the game clipped to the steering limit (there the
        noise changes nothing the car does)."""
        return {"clipped": state["episode_clipped"]}
