"""QLFIS: the Q(λ)-learning fuzzy inference system of Desouky & Schwartz (2011), §5.

Actor: a fuzzy logic controller, a zero-order TSK on (δ, δ̇) (eqs. (32)–(33)).  Critic: a zero-order TSK that
approximates Q(s, a).  Per tick, for every learner at once:

    u = FLC(s_t);  u_c = u + n(0, σ_n)                                 exploration (§5)
    Δ = r_{t+1} + γ Q(s_{t+1}, FLC(s_{t+1})) − Q(s_t, a_t)              eq. (5), the greedy action for the max
    critic:  e ← γλ e + ∂Q/∂φ;  φ ← φ + η Δ e                          eqs. (6), (30)   (TDLambda)
    actor:   φ ← φ + ξ Δ (u_c − u)/σ_n ∂u/∂φ                           eq. (31)         (TDLambda, λ = 0)

with η and ξ decreasing linearly over the episodes (eqs. (38)–(39)).  The gradients are the closed forms that
the TSK layer owns (eqs. (25), (28), (29)); the traces and updates are :func:`fuzzytorch.optim.td_lambda`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor, nn

from fuzzytorch import rng
from fuzzytorch._checks import check_choice, check_range
from fuzzytorch.agents.base import Agent, State, Transition, prefixed, sub
from fuzzytorch.agents.inputs import FuzzyInputs, even_sets, fuzzy_inputs
from fuzzytorch.nn import TSK
from fuzzytorch.optim import Traces, td_lambda


@dataclass
class QLFISConfig:
    """QLFIS hyper-parameters; the defaults are the paper's §6.2 (and, where it is silent, the faithful reading).

    Attributes:
        gamma, lam: discount γ and trace decay λ of the critic's TD(λ) (§6.2: 0.95, 0.9).
        critic_lr_start, critic_lr_end: η of eq. (38), from 0.1 to 0.01 over the episodes.
        actor_lr_start, actor_lr_end: ξ of eq. (39), from 0.01 to 0.001.
        exploration_std: σ_n of the Gaussian exploration noise (§6.2: 0.08).
        exploration_decay: "none" (QLFIS) or "inverse_episode" (σ_n / i, Dai et al.'s schedule in §6.3).
        n_mfs: Gaussian sets per input (3: N, Z, P).
        critic_inputs: "state_action" (Q(s, a) on (δ, δ̇, a), 27 rules: the paper's "FIS approximates Q(s, a)")
            or "state" (a state-only critic on (δ, δ̇), 9 rules).
        bootstrap_on_truncation: at the 60 s time limit, bootstrap from Q(s', a') (the limit is not a terminal
            state of the game); False treats it as terminal.
        tune_inputs: tune the sets' centres and widths as well as the consequents (the paper tunes both).
        delta_range, delta_dot_range: initial centres at (−r, 0, r) for δ (rad) and δ̇ (rad/s) (the two-car game's
            observations ``delta`` and ``delta_dot``; other games ignore them).
        inputs: the observations the actor and the critic see, by name (null: the game's default; on the two-car
            game (δ, δ̇), with ``game.distance_input`` also ``D``).
        ranges: ``{observation name: [low, high]}``: the span of the initial sets on that input, in place of the
            observation space's range (e.g. ``method.ranges={velocity: [-0.07, 0.07]}``).
        mf_overlap: initial width σ as a fraction of the spacing between centres (0.75: σ = 0.75 for δ).
        action_mf_overlap: the same for the critic's action input, whose centres span the steering limit.
        initial_consequents: initial value of every consequent (0: the learner knows nothing).

    Departures from the printed method (defaults: as printed; see ``docs/ablation.md`` for what each changes):
        actor_signal: the error that scales the actor's step in eq. (31): "td_error" (Δ of eq. (5), as printed)
            or "advantage": ``Q(s, a) − Q(s, FLC(s))``, the critic's estimate of how much better the explored
            action was than the controller's own (both at the applied, clipped, steering).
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

    name: str = "qlfis"
    gamma: float = 0.95
    lam: float = 0.9
    critic_lr_start: float = 0.1
    critic_lr_end: float = 0.01
    actor_lr_start: float = 0.01
    actor_lr_end: float = 0.001
    exploration_std: float = 0.08
    exploration_decay: str = "none"
    n_mfs: int = 3
    critic_inputs: str = "state_action"
    bootstrap_on_truncation: bool = True
    tune_inputs: bool = True
    delta_range: float = 1.0
    delta_dot_range: float = 2.0
    mf_overlap: float = 0.75
    action_mf_overlap: float = 0.7
    initial_consequents: float = 0.0
    actor_signal: str = "td_error"
    actor_action: str = "exploring"
    actor_output: str = "linear"
    bound_consequents: bool = False
    actor_warmup: int = 0
    symmetry: str = "none"
    inputs: list[str] | None = None
    ranges: dict[str, list[float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        p = "method"
        check_range(p, "gamma", self.gamma, 0, 1, low_open=True)
        check_range(p, "lam", self.lam, 0, 1)
        for name in ("critic_lr_start", "critic_lr_end", "actor_lr_start", "actor_lr_end"):
            check_range(p, name, getattr(self, name), 0, None)
        check_range(p, "exploration_std", self.exploration_std, 0, None, low_open=True)
        check_choice(p, "exploration_decay", self.exploration_decay, ("none", "inverse_episode"))
        check_range(p, "n_mfs", self.n_mfs, 2, 9)
        for name, span in dict(self.ranges).items():
            if len(span) != 2 or not float(span[0]) < float(span[1]):
                raise ValueError(f"method.ranges.{name} must be [low, high] with low < high, got {list(span)}")
        if self.inputs is not None and not list(self.inputs):
            raise ValueError("method.inputs must name at least one observation (or be null: the game's default)")
        check_choice(p, "critic_inputs", self.critic_inputs, ("state_action", "state"))
        for name in ("delta_range", "delta_dot_range", "mf_overlap", "action_mf_overlap"):
            check_range(p, name, getattr(self, name), 0, None, low_open=True)
        check_choice(p, "actor_signal", self.actor_signal, ("td_error", "advantage", "reward", "value_td_error"))
        check_choice(p, "actor_action", self.actor_action, ("exploring", "applied"))
        check_choice(p, "actor_output", self.actor_output, ("linear", "tanh"))
        check_range(p, "actor_warmup", self.actor_warmup, 0, None)
        check_choice(p, "symmetry", self.symmetry, ("none", "actor", "actor_critic"))


def _sets(n_mfs: int, half_range: float, overlap: float) -> tuple[Tensor, Tensor]:
    return even_sets(-half_range, half_range, n_mfs, overlap)


def distance_sets(n_mfs: int, distance_range: float, overlap: float) -> tuple[Tensor, Tensor]:
    """``n_mfs`` Gaussian sets over the distance ``D`` in ``[0, distance_range]``: centres evenly spaced from 0 to
    ``distance_range`` (near … far), widths as for δ and δ̇ (``overlap`` × the spacing)."""
    return even_sets(0.0, distance_range, n_mfs, overlap)


def state_sets(cfg: QLFISConfig, distance_range: float | None = None) -> tuple[list, list, list[str]]:
    """The initial sets of the state inputs, ``(centres, widths, names)`` per input: δ and δ̇, and with
    ``distance_range`` the distance ``D`` (:func:`distance_sets`, §8's future work) — the inputs that the actor
    and the critic share on the two-car game when no :class:`~fuzzytorch.agents.inputs.FuzzyInputs` are given."""
    inputs = [("delta", _sets(cfg.n_mfs, cfg.delta_range, cfg.mf_overlap)),
              ("delta_dot", _sets(cfg.n_mfs, cfg.delta_dot_range, cfg.mf_overlap))]
    if distance_range is not None:
        inputs.append(("D", distance_sets(cfg.n_mfs, distance_range, cfg.mf_overlap)))
    return [c for _, (c, _) in inputs], [s for _, (_, s) in inputs], [name for name, _ in inputs]


def paper_inputs(cfg: QLFISConfig, distance_range: float | None = None) -> FuzzyInputs:
    """The two-car game's inputs when none are given: observations 0, 1 (and 2, ``D``) with :func:`state_sets`;
    the mirror flips δ and δ̇, not ``D``."""
    centers, sigmas, names = state_sets(cfg, distance_range)
    return FuzzyInputs(tuple(names), tuple(range(len(names))), torch.stack(centers), torch.stack(sigmas),
                       mirrored=(True, True, False)[:len(names)])


def configured_inputs(cfg: QLFISConfig, space, names: tuple[str, ...], mirrored: tuple[bool, ...] | None
                      ) -> FuzzyInputs:
    """The inputs of a fuzzy method on a game's observation ``space``: the observations ``cfg.inputs`` (default:
    ``names``, the game's choice), ``cfg.n_mfs`` sets on each over the space's ranges, or ``cfg.ranges`` (and, on
    the two-car game, ``delta_range``/``delta_dot_range``), widths ``cfg.mf_overlap`` × the spacing."""
    legacy = {"delta": cfg.delta_range, "delta_dot": cfg.delta_dot_range}
    ranges = {name: (-r, r) for name, r in legacy.items() if name in space.names}
    ranges.update({name: tuple(span) for name, span in cfg.ranges.items()})
    chosen = tuple(cfg.inputs) if cfg.inputs is not None else names
    return fuzzy_inputs(space, chosen, cfg.n_mfs, cfg.mf_overlap, ranges, mirrored)


def agent_inputs(cfg: QLFISConfig, inputs: FuzzyInputs | None, distance_range: float | None) -> FuzzyInputs:
    """``inputs``, or the two-car game's (:func:`paper_inputs`); a mirror-symmetric method needs the flags."""
    inputs = paper_inputs(cfg, distance_range) if inputs is None else inputs
    if getattr(cfg, "symmetry", "none") != "none" and inputs.mirrored is None:
        raise ValueError(f"method.symmetry={cfg.symmetry} needs a game with a mirror symmetry; this game has none: "
                         "set method.symmetry=none")
    return inputs


def build_fuzzy_actor(cfg: QLFISConfig, learners: int, dtype: torch.dtype, device: torch.device | str,
                      output_name: str = "u", distance_range: float | None = None,
                      inputs: FuzzyInputs | None = None) -> TSK:
    """The FLC of §5.1: zero-order TSK on ``inputs`` (default: (δ, δ̇), with ``distance_range`` also the distance
    ``D``, :func:`paper_inputs`), ``n_mfs`` sets per input, consequents all ``initial_consequents``."""
    inputs = paper_inputs(cfg, distance_range) if inputs is None else inputs
    n = len(inputs.names)
    return TSK(
        n, 1, cfg.n_mfs, learners=learners, centers=inputs.centers, sigmas=inputs.sigmas,
        consequents=torch.full((cfg.n_mfs ** n, 1), cfg.initial_consequents, dtype=torch.float64),
        input_names=list(inputs.names), output_names=[output_name], dtype=dtype, device=device,
    )


def episode_schedules(cfg: QLFISConfig, state: State, mask: Tensor, episode: Tensor, episodes: int) -> State:
    """``state`` with the learning rates and the exploration noise of the learners in ``mask`` (bool ``(L,)``) set
    for their episode ``episode`` (``(L,)``, 1-based) of ``episodes``: ``critic_lr`` by eq. (38), ``actor_lr`` by
    eq. (39), ``noise_std`` by ``cfg.exploration_decay``.  Shared by every agent whose config has these fields."""
    progress = (episode.to(state["critic_lr"].dtype) / episodes).clamp(max=1.0)  # a grown budget holds the end
    eta = cfg.critic_lr_start - (cfg.critic_lr_start - cfg.critic_lr_end) * progress  # eq. (38)
    xi = cfg.actor_lr_start - (cfg.actor_lr_start - cfg.actor_lr_end) * progress  # eq. (39)
    new = dict(state)
    new["critic_lr"] = torch.where(mask, eta, state["critic_lr"])
    new["actor_lr"] = torch.where(mask, xi, state["actor_lr"])
    if cfg.exploration_decay == "inverse_episode":
        std = cfg.exploration_std / episode.to(state["noise_std"].dtype)
        new["noise_std"] = torch.where(mask, std, state["noise_std"])
    return new


def mirror_symmetric(params: State, odd: bool = True, mirrored: tuple[bool, ...] | None = None) -> State:
    """The nearest mirror-symmetric grid TSK: odd, ``f(−x) = −f(x)`` (a controller), or even, ``f(−x) = f(x)``
    (a value), in the inputs flagged by ``mirrored`` (default: all; an input such as the distance ``D`` is not
    mirrored).  Each mirrored input's sets are mirrored about 0 (centres ``m_i = −m_{M−1−i}``, equal widths) and
    each rule's consequent is minus (odd) or equal to (even) its mirror rule's, the rule with the sets of the
    mirrored inputs reversed (sets ordered from negative to positive).  The game is mirror-symmetric, so
    (δ, δ̇) → (−δ, −δ̇) maps the best steering u to −u and leaves the value unchanged."""
    out = dict(params)
    k = params["consequents"]
    c, s = params["antecedent.centers"], params["antecedent.sigmas"]
    n, m = c.shape[-2:]
    mirrored = (True,) * n if mirrored is None else tuple(mirrored)
    if len(mirrored) != n:
        raise ValueError(f"mirrored must flag each of the {n} inputs, got {len(mirrored)} flags")
    lead = k.dim() - 2  # (L, R, O): rules at dim lead
    grid = k.reshape(*k.shape[:lead], *([m] * n), k.shape[-1])
    flipped = grid.flip([lead + i for i, f in enumerate(mirrored) if f]).reshape(k.shape)
    out["consequents"] = (k - flipped) / 2 if odd else (k + flipped) / 2
    centers, sigmas = (c - c.flip(-1)) / 2, (s.abs() + s.abs().flip(-1)) / 2
    if not all(mirrored):  # keep the unmirrored inputs' sets (n is at most a handful: no tensor of flags)
        centers = torch.stack([centers[..., i, :] if f else c[..., i, :] for i, f in enumerate(mirrored)], dim=-2)
        sigmas = torch.stack([sigmas[..., i, :] if f else s[..., i, :] for i, f in enumerate(mirrored)], dim=-2)
    out["antecedent.centers"], out["antecedent.sigmas"] = centers, sigmas
    return out


class QLFISAgent(Agent):
    """QLFIS for ``learners`` independent learners of one role (pursuer or evader).

    State (``self.state()``): ``actor.*`` and ``critic.*`` (the two TSKs' parameters), ``critic_trace.*`` (the
    critic's eligibility traces, one per trained parameter), ``critic_lr`` and ``actor_lr`` (η and ξ, set at each
    episode start), ``noise_std`` (σ_n), ``keys`` (the learners' random keys) and ``episode_clipped`` (the
    episode's ticks whose exploring action was clipped, for diagnosis), each ``(L, …)``.

    Args:
        cfg: hyper-parameters.
        learners: number of learners ``L``.
        keys: per-learner random keys ``(L,)`` (:func:`fuzzytorch.rng.learner_keys`).
        max_steer: the role's action bound: actions in ``[-max_steer, max_steer]`` (the critic's action sets span it).
        episodes: the "Max. Episodes" of eqs. (38)–(39); from that episode on, η and ξ keep their end values.
        stream: the random stream of the exploration noise (differs per role).
        distance_range: if given (and ``inputs`` not), the actor and the critic also see the distance ``D``
            (observation index 2), with ``n_mfs`` sets over ``[0, distance_range]`` (:func:`distance_sets`): §8's
            "position as an input".
        inputs: the observations the actor and the critic see and their initial sets
            (:func:`~fuzzytorch.agents.inputs.fuzzy_inputs` of the game's observation space); default: the
            two-car game's (δ, δ̇) with the paper's sets (:func:`paper_inputs`).
    """

    learns = True

    def __init__(self, cfg: QLFISConfig, learners: int, keys: Tensor, max_steer: float, episodes: int,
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
        self.critic = self._build_critic(cfg, learners, max_steer, dtype, device, self.inputs)
        # which inputs the mirror (s, a) → (−s, −a) flips: the game's flags (δ, δ̇ but not D), and the action
        mirrored = self.inputs.mirrored or (False,) * len(self.inputs.names)
        self.actor_mirror = mirrored
        self.critic_mirror = mirrored + (True,) * (self.critic.in_features - len(mirrored))
        self.actor_trained = TSK.PARAMETERS if cfg.tune_inputs else ("consequents",)
        self.critic_trained = self._critic_trained()
        self.critic_trace = Traces((k, p) for k, p in self.critic.named_parameters() if k in self.critic_trained)
        zeros = torch.zeros(learners, dtype=dtype, device=device)
        self.register_buffer("keys", keys.to(device=device, dtype=torch.int64).view(learners).clone())
        self.register_buffer("noise_std", torch.full_like(zeros, cfg.exploration_std))  # σ_n
        self.register_buffer("critic_lr", zeros.clone())  # η, eq. (38)
        self.register_buffer("actor_lr", zeros.clone())  # ξ, eq. (39)
        self.register_buffer("episode_clipped", zeros.clone())  # ticks of this episode whose u_c was clipped

    def _critic_trained(self) -> tuple[str, ...]:
        return TSK.PARAMETERS if self.cfg.tune_inputs else ("consequents",)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        # checkpoints written before the clipped-tick counter existed load with a count of 0
        state_dict.setdefault(prefix + "episode_clipped", torch.zeros_like(self.episode_clipped))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    @staticmethod
    def _build_critic(cfg: QLFISConfig, learners: int, max_steer: float, dtype: torch.dtype,
                      device: torch.device | str, inputs: FuzzyInputs) -> nn.Module:
        centers, sigmas, names = list(inputs.centers), list(inputs.sigmas), list(inputs.names)
        if cfg.critic_inputs == "state_action":
            c_u, s_u = _sets(cfg.n_mfs, max_steer, cfg.action_mf_overlap)
            centers.append(c_u)
            sigmas.append(s_u)
            names.append("u")
        return TSK(len(names), 1, cfg.n_mfs, learners=learners, centers=torch.stack(centers),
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
        return self._squash(self.actor.output(self.inputs(obs), sub(state, "actor")).squeeze(-1))

    def _squash(self, y: Tensor) -> Tensor:
        return self.max_steer * torch.tanh(y / self.max_steer) if self.cfg.actor_output == "tanh" else y

    def actor_output_and_gradients(self, state: State, obs: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """``u`` ``(L,)`` and ``∂u/∂φ`` of the actor's parameters (eqs. (25), (28), (29), through the squashing)."""
        y, dy = self.actor.output_and_gradients(self.inputs(obs), sub(state, "actor"))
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
        new = episode_schedules(self.cfg, state, mask, episode, self.episodes)
        if self.cfg.actor_warmup:  # the actor learns from episode actor_warmup + 1 on
            new["actor_lr"] = torch.where(mask & (episode <= self.cfg.actor_warmup), torch.zeros_like(new["actor_lr"]),
                                          new["actor_lr"])
        new["episode_clipped"] = torch.where(mask, torch.zeros_like(state["episode_clipped"]), state["episode_clipped"])
        for name, trace in sub(state, "critic_trace").items():  # e_0 = 0 each episode, eq. (6)
            keep = mask.view(-1, *([1] * (trace.dim() - 1)))
            new[f"critic_trace.{name}"] = torch.where(keep, torch.zeros_like(trace), trace)
        return new

    def act(self, state: State, obs: Tensor, steps: Tensor) -> Tensor:
        u = self.u(state, obs)
        return u + state["noise_std"] * rng.normal(state["keys"], self.stream, steps, u.dtype)  # u + n(0, σ_n)

    def learn(self, state: State, t: Transition) -> tuple[State, Tensor]:
        cfg = self.cfg
        next_q = self.q(state, t.next_obs, self.u(state, t.next_obs))  # max_a Q(s', a) at the greedy action
        final = t.terminated if cfg.bootstrap_on_truncation else t.terminated | t.truncated
        target = t.reward + cfg.gamma * torch.where(final, torch.zeros_like(next_q), next_q)
        critic = sub(state, "critic")
        q, dq = self.critic.output_and_gradients(self.critic_input(t.obs, t.applied), critic)
        td_error = target - q  # eq. (5)
        update = t.active & torch.isfinite(td_error)  # a non-finite TD error is reported, never applied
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
        signal = error * (explored - u) / state["noise_std"]  # Δ (u_c − u) / σ_n
        actor, _ = td_lambda(sub(state, "actor"), {k: du[k] for k in self.actor_trained}, signal, state["actor_lr"],
                             0.0, active=update)  # eq. (31): no trace
        if cfg.bound_consequents:
            actor["consequents"] = actor["consequents"].clamp(-self.max_steer, self.max_steer)
        if cfg.symmetry != "none":
            actor = mirror_symmetric(actor, odd=True, mirrored=self.actor_mirror)
        if cfg.symmetry == "actor_critic":
            critic = mirror_symmetric(critic, odd=False, mirrored=self.critic_mirror)
        clipped = state["episode_clipped"] + (t.active & (t.action != t.applied)).to(td_error.dtype)
        new = {**state, **prefixed(critic, "critic"), **prefixed(traces, "critic_trace"), **prefixed(actor, "actor"),
               "episode_clipped": clipped}
        return new, td_error

    def episode_statistics(self, state: State) -> State:
        """``clipped``: the ticks whose exploring action ``u_c`` the game clipped to the steering limit (there the
        noise changes nothing the car does)."""
        return {"clipped": state["episode_clipped"]}

    def greedy(self, state: State, obs: Tensor) -> Tensor:
        return self.u(state, obs)
