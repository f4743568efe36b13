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

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from fuzzytorch import rng
from fuzzytorch._checks import check_choice, check_range
from fuzzytorch.agents.base import Agent, State, Transition, prefixed, sub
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
        delta_range, delta_dot_range: initial centres at (−r, 0, r) for δ (rad) and δ̇ (rad/s).
        mf_overlap: initial width σ as a fraction of the spacing between centres (0.75: σ = 0.75 for δ).
        action_mf_overlap: the same for the critic's action input, whose centres span the steering limit.
        initial_consequents: initial value of every consequent (0: the learner knows nothing).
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

    def __post_init__(self) -> None:
        p = "method"
        check_range(p, "gamma", self.gamma, 0, 1, low_open=True)
        check_range(p, "lam", self.lam, 0, 1)
        for name in ("critic_lr_start", "critic_lr_end", "actor_lr_start", "actor_lr_end"):
            check_range(p, name, getattr(self, name), 0, None)
        check_range(p, "exploration_std", self.exploration_std, 0, None, low_open=True)
        check_choice(p, "exploration_decay", self.exploration_decay, ("none", "inverse_episode"))
        check_range(p, "n_mfs", self.n_mfs, 2, 9)
        check_choice(p, "critic_inputs", self.critic_inputs, ("state_action", "state"))
        for name in ("delta_range", "delta_dot_range", "mf_overlap", "action_mf_overlap"):
            check_range(p, name, getattr(self, name), 0, None, low_open=True)


def _sets(n_mfs: int, half_range: float, overlap: float) -> tuple[Tensor, Tensor]:
    centers = torch.linspace(-half_range, half_range, n_mfs, dtype=torch.float64)
    sigma = overlap * 2 * half_range / (n_mfs - 1)
    return centers, torch.full((n_mfs,), sigma, dtype=torch.float64)


def build_fuzzy_actor(cfg: QLFISConfig, learners: int, dtype: torch.dtype, device: torch.device | str,
                      output_name: str = "u") -> TSK:
    """The FLC of §5.1: zero-order TSK on (δ, δ̇), ``n_mfs`` sets per input, consequents all ``initial_consequents``."""
    c_d, s_d = _sets(cfg.n_mfs, cfg.delta_range, cfg.mf_overlap)
    c_dd, s_dd = _sets(cfg.n_mfs, cfg.delta_dot_range, cfg.mf_overlap)
    return TSK(
        2, 1, cfg.n_mfs, learners=learners, centers=torch.stack([c_d, c_dd]), sigmas=torch.stack([s_d, s_dd]),
        consequents=torch.full((cfg.n_mfs**2, 1), cfg.initial_consequents, dtype=torch.float64),
        input_names=["delta", "delta_dot"], output_names=[output_name], dtype=dtype, device=device,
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


class QLFISAgent(Agent):
    """QLFIS for ``learners`` independent learners of one role (pursuer or evader).

    State (``self.state()``): ``actor.*`` and ``critic.*`` (the two TSKs' parameters), ``critic_trace.*`` (the
    critic's eligibility traces, one per trained parameter), ``critic_lr`` and ``actor_lr`` (η and ξ, set at each
    episode start), ``noise_std`` (σ_n) and ``keys`` (the learners' random keys), each ``(L, …)``.

    Args:
        cfg: hyper-parameters.
        learners: number of learners ``L``.
        keys: per-learner random keys ``(L,)`` (:func:`fuzzytorch.rng.learner_keys`).
        max_steer: the role's steering limit (the critic's action sets span it).
        episodes: the "Max. Episodes" of eqs. (38)–(39); from that episode on, η and ξ keep their end values.
        stream: the random stream of the exploration noise (differs per role).
    """

    learns = True

    def __init__(self, cfg: QLFISConfig, learners: int, keys: Tensor, max_steer: float, episodes: int,
                 dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu",
                 stream: int = rng.EXPLORATION) -> None:
        super().__init__(learners)
        self.cfg = cfg
        self.episodes = episodes
        self.stream = stream
        self.max_steer = max_steer
        self.actor = build_fuzzy_actor(cfg, learners, dtype, device)
        self.critic = self._build_critic(cfg, learners, max_steer, dtype, device)
        self.actor_trained = TSK.PARAMETERS if cfg.tune_inputs else ("consequents",)
        self.critic_trained = self._critic_trained()
        self.critic_trace = Traces((k, p) for k, p in self.critic.named_parameters() if k in self.critic_trained)
        zeros = torch.zeros(learners, dtype=dtype, device=device)
        self.register_buffer("keys", keys.to(device=device, dtype=torch.int64).view(learners).clone())
        self.register_buffer("noise_std", torch.full_like(zeros, cfg.exploration_std))  # σ_n
        self.register_buffer("critic_lr", zeros.clone())  # η, eq. (38)
        self.register_buffer("actor_lr", zeros.clone())  # ξ, eq. (39)

    def _critic_trained(self) -> tuple[str, ...]:
        return TSK.PARAMETERS if self.cfg.tune_inputs else ("consequents",)

    @staticmethod
    def _build_critic(cfg: QLFISConfig, learners: int, max_steer: float, dtype: torch.dtype,
                      device: torch.device | str) -> nn.Module:
        c_d, s_d = _sets(cfg.n_mfs, cfg.delta_range, cfg.mf_overlap)
        c_dd, s_dd = _sets(cfg.n_mfs, cfg.delta_dot_range, cfg.mf_overlap)
        centers, sigmas, names = [c_d, c_dd], [s_d, s_dd], ["delta", "delta_dot"]
        if cfg.critic_inputs == "state_action":
            c_u, s_u = _sets(cfg.n_mfs, max_steer, cfg.action_mf_overlap)
            centers.append(c_u)
            sigmas.append(s_u)
            names.append("u")
        return TSK(len(names), 1, cfg.n_mfs, learners=learners, centers=torch.stack(centers),
                   sigmas=torch.stack(sigmas), input_names=names, output_names=["Q"], dtype=dtype, device=device)

    # ------------------------------------------------------------------ the approximators
    def critic_input(self, obs: Tensor, action: Tensor) -> Tensor:
        """What the critic sees: (δ, δ̇, a) (``critic_inputs="state_action"``) or (δ, δ̇)."""
        x = obs[..., :2]
        if self.cfg.critic_inputs == "state_action":
            x = torch.cat([x, action.unsqueeze(-1)], dim=-1)
        return x

    def u(self, state: State, obs: Tensor) -> Tensor:
        """The FLC's steering ``u = FLC(δ, δ̇)``, eq. (33), for observations ``(L, *, 4)``."""
        return self.actor.output(obs[..., :2], sub(state, "actor")).squeeze(-1)

    def q(self, state: State, obs: Tensor, action: Tensor) -> Tensor:
        """The critic's ``Q(s, a)`` for observations ``(L, *, 4)`` and actions ``(L, *)``."""
        return self.critic.output(self.critic_input(obs, action), sub(state, "critic")).squeeze(-1)

    # ------------------------------------------------------------------ the protocol
    def begin_episode(self, state: State, mask: Tensor, episode: Tensor) -> State:
        new = episode_schedules(self.cfg, state, mask, episode, self.episodes)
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
        actor = sub(state, "actor")
        u, du = self.actor.output_and_gradients(t.obs[..., :2], actor)
        signal = td_error * (t.action - u) / state["noise_std"]  # Δ (u_c − u) / σ_n
        actor, _ = td_lambda(actor, {k: du[k] for k in self.actor_trained}, signal, state["actor_lr"], 0.0,
                             active=update)  # eq. (31): no trace
        new = {**state, **prefixed(critic, "critic"), **prefixed(traces, "critic_trace"), **prefixed(actor, "actor")}
        return new, td_error

    def greedy(self, state: State, obs: Tensor) -> Tensor:
        return self.u(state, obs)
