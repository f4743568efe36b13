"""FACL: the fuzzy actor–critic learning of Givigi, Schwartz & Lu (J. Intell. Robot. Syst., 2010).

As the authors' later description and code give it.  Actor: QLFIS's fuzzy controller, a zero-order TSK
``u(δ, δ̇)`` (9 rules, :func:`~fuzzytorch.agents.qlfis.build_fuzzy_actor`).  Critic: a zero-order TSK of the
**state value** ``V(δ, δ̇)`` on the actor's inputs, with the actor's initial sets and consequents 0.  Per tick, for
every learner at once::

    u' = u(s_t) + n,  n ~ N(0, σ)                                     exploration
    Δ = r_{t+1} + γ V(s_{t+1}) − V(s_t),  V(s_{t+1}) = 0 at capture     one step, no eligibility trace
    critic:  c_l ← c_l + α Δ Φ̄_l(s_t)                                  consequents only
    actor:   w_l ← w_l + β sign(Δ (u' − u)) Φ̄_l(s_t)                   consequents only
             (``actor_update="linear"``: w_l ← w_l + β Δ (u' − u)/σ Φ̄_l(s_t), QLFIS's eq. (31) form)

``Φ̄_l`` is rule ``l``'s normalised firing strength (eq. (12)), which is both ``∂V/∂c_l`` and ``∂u/∂w_l``
(eq. (25)): the updates are :func:`fuzzytorch.optim.td_lambda` steps with no trace along the layers' closed-form
gradients.  What the sources do not give (α, β, γ, σ and their schedules) defaults to the QLFIS paper's values:
γ = 0.95, σ = 0.08, α from 0.1 to 0.01 by eq. (38) and β from 0.01 to 0.001 by eq. (39).

:class:`FACLAgent` is also the base of RGFACL (:mod:`fuzzytorch.agents.rgfacl`), which changes only the direction
the critic moves along (:meth:`FACLAgent.critic_step`) and what is tuned.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

import torch
from torch import Tensor

from fuzzytorch import rng
from fuzzytorch._checks import check_choice, check_range
from fuzzytorch.agents.base import Agent, State, Transition, prefixed, sub
from fuzzytorch.agents.inputs import FuzzyInputs
from fuzzytorch.agents.qlfis import QLFISConfig, agent_inputs, build_fuzzy_actor, episode_schedules
from fuzzytorch.nn import TSK
from fuzzytorch.optim import td_lambda

ACTOR_UPDATES = ("sign", "linear")


@dataclass
class FACLConfig:
    """FACL hyper-parameters.  The update laws are the authors' (their description and code); every value they do
    not give is an option whose default is the QLFIS paper's (§6.2) or QLFIS's reading.

    Choices (each an option, its default first):

    - γ = 0.95, σ = 0.08 (§6.2's QLFIS values; FACL's are not known);
    - α (critic) from 0.1 to 0.01 by eq. (38), β (actor) from 0.01 to 0.001 by eq. (39), over the episodes;
    - the actor's signal: ``sign(Δ (u' − u))`` (the authors' code), or ``Δ (u' − u)/σ`` (``actor_update=linear``);
    - one-step TD error, no trace (the authors'); V(s') = 0 at capture; at the 60 s limit V(s') is bootstrapped
      (QLFIS's ``bootstrap_on_truncation``: the limit is not a state of the game);
    - consequents only (the authors'); ``tune_inputs=true`` also moves the sets along ``∂V/∂φ`` and ``∂u/∂φ``;
    - the actor's initial sets as QLFIS's actor (δ at (−1, 0, 1) rad, δ̇ at (−2, 0, 2) rad/s, σ 0.75 of the
      spacing), consequents 0; the critic has the same sets and consequents 0.

    Attributes:
        gamma: discount γ.
        critic_lr_start, critic_lr_end: α, linear in the episode (eq. (38)'s schedule).
        actor_lr_start, actor_lr_end: β, likewise (eq. (39)'s schedule).
        exploration_std: σ of the Gaussian exploration noise n.
        exploration_decay: "none" or "inverse_episode" (σ / i).
        actor_update: "sign" or "linear".
        bootstrap_on_truncation: at the time limit, bootstrap from V(s'); False treats it as terminal (V(s') = 0).
        tune_inputs: also tune both systems' centres and widths.
        lr_decay: null (the linear schedules above), or a factor: α and β are ``*_lr_start × lr_decay^(i−1)`` in
            episode ``i`` (the ``_end`` values unused; Awheda & Schwartz's code: 0.999 a game).
        exploration_std_decay: null (``exploration_decay`` decides), or a factor: σ is ``exploration_std ×
            exploration_std_decay^(i−1)`` in episode ``i`` (their code: 0.99 a game).
        n_mfs, delta_range, delta_dot_range, mf_overlap, initial_consequents, inputs, ranges: the actor's inputs,
            initial sets and consequents, as in :class:`~fuzzytorch.agents.qlfis.QLFISConfig` (the critic's inputs
            and sets are the same).
    """

    name: str = "facl"
    gamma: float = 0.95
    critic_lr_start: float = 0.1
    critic_lr_end: float = 0.01
    actor_lr_start: float = 0.01
    actor_lr_end: float = 0.001
    exploration_std: float = 0.08
    exploration_decay: str = "none"
    actor_update: str = "sign"
    bootstrap_on_truncation: bool = True
    tune_inputs: bool = False
    lr_decay: float | None = None
    exploration_std_decay: float | None = None
    n_mfs: int = 3
    delta_range: float = 1.0
    delta_dot_range: float = 2.0
    mf_overlap: float = 0.75
    initial_consequents: float = 0.0
    inputs: list[str] | None = None
    ranges: dict[str, list[float]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        shared = {f.name for f in fields(QLFISConfig)} - {"name"}
        QLFISConfig(**{k: v for k, v in vars(self).items() if k in shared})  # the shared checks, same messages
        check_choice("method", "actor_update", self.actor_update, ACTOR_UPDATES)
        for name in ("lr_decay", "exploration_std_decay"):
            if getattr(self, name) is not None:
                check_range("method", name, getattr(self, name), 0.0, 1.0, low_open=True)


def geometric_schedules(cfg: FACLConfig, state: State, mask: Tensor, episode: Tensor) -> State:
    """``state`` with α, β (``cfg.lr_decay``) and σ (``cfg.exploration_std_decay``) of the learners in ``mask`` set
    to their starts × the factor ``^(episode − 1)``, for the factors that are given (the others as they are)."""
    new = dict(state)
    steps = (episode - 1).to(state["critic_lr"].dtype)
    decays = {"critic_lr": (cfg.critic_lr_start, cfg.lr_decay), "actor_lr": (cfg.actor_lr_start, cfg.lr_decay),
              "noise_std": (cfg.exploration_std, cfg.exploration_std_decay)}
    for name, (start, factor) in decays.items():
        if factor is not None:
            new[name] = torch.where(mask, start * factor ** steps, state[name])
    return new


def one_step_td_error(reward: Tensor, gamma: float, final: Tensor, next_value: Tensor, value: Tensor) -> Tensor:
    """``Δ = r + γ V(s') − V(s)`` with ``V(s') = 0`` where ``final`` (capture), every argument ``(L,)``."""
    return reward + gamma * torch.where(final, torch.zeros_like(next_value), next_value) - value


class FACLAgent(Agent):
    """FACL for ``learners`` independent learners of one role (pursuer or evader).

    State (``self.state()``): ``actor.*`` and ``critic.*`` (the two TSKs' parameters), ``critic_lr`` (α) and
    ``actor_lr`` (β), set at each episode start, ``noise_std`` (σ) and ``keys`` (the learners' random keys), each
    ``(L, …)``.  No trace.

    Args:
        cfg: hyper-parameters.
        learners: number of learners ``L``.
        keys: per-learner random keys ``(L,)`` (:func:`fuzzytorch.rng.learner_keys`).
        max_steer: the role's steering limit (unused: the critic sees no action, and the game clips the actor).
        episodes: the number of episodes, the "Max. Episodes" of the schedules of eqs. (38)–(39).
        stream: the random stream of the exploration noise (differs per role).
        distance_range: if given (and ``inputs`` not), the actor and the critic also see the distance ``D``
            (observation index 2), with ``n_mfs`` sets over ``[0, distance_range]``
            (:func:`~fuzzytorch.agents.qlfis.distance_sets`).
        inputs: the observations both systems see and their initial sets
            (:func:`~fuzzytorch.agents.inputs.fuzzy_inputs`); default: the two-car game's (δ, δ̇).

    Shape:
        - ``act``: observations ``(L, 4)`` -> actions ``(L,)``; ``greedy``: ``(L, *, 4)`` -> ``(L, *)``.

    Examples::

        >>> agent = FACLAgent(FACLConfig(), learners=4, keys=rng.learner_keys(0, 4), max_steer=0.5, episodes=100)
        >>> agent.greedy(agent.state(), torch.zeros(4, 6, 4, dtype=torch.float64)).shape
        torch.Size([4, 6])
    """

    learns = True

    def __init__(self, cfg: FACLConfig, learners: int, keys: Tensor, max_steer: float, episodes: int,
                 dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu",
                 stream: int = rng.EXPLORATION, distance_range: float | None = None,
                 inputs: FuzzyInputs | None = None) -> None:
        super().__init__(learners)
        self.cfg = cfg
        self.episodes = episodes
        self.stream = stream
        self.observed = agent_inputs(cfg, inputs, distance_range)
        self.actor = build_fuzzy_actor(cfg, learners, dtype, device, inputs=self.observed)
        self.critic = build_fuzzy_actor(dataclasses.replace(cfg, initial_consequents=0.0), learners, dtype, device,
                                        output_name="V", inputs=self.observed)
        self.trained = TSK.PARAMETERS if cfg.tune_inputs else ("consequents",)
        zeros = torch.zeros(learners, dtype=dtype, device=device)
        self.register_buffer("keys", keys.to(device=device, dtype=torch.int64).view(learners).clone())
        self.register_buffer("noise_std", torch.full_like(zeros, cfg.exploration_std))  # σ
        self.register_buffer("critic_lr", zeros.clone())  # α
        self.register_buffer("actor_lr", zeros.clone())  # β

    # ------------------------------------------------------------------ the approximators
    def inputs(self, obs: Tensor) -> Tensor:
        """What the actor and the critic see of observations ``(…, n_obs)``: on the two-car game ``(δ, δ̇)``, or
        ``(δ, δ̇, D)``."""
        return self.observed(obs)

    def u(self, state: State, obs: Tensor) -> Tensor:
        """The actor's steering ``u(δ, δ̇)`` for observations ``(L, *, 4)``."""
        return torch.func.functional_call(self.actor, sub(state, "actor"), (self.inputs(obs),)).squeeze(-1)

    def value(self, state: State, obs: Tensor) -> Tensor:
        """The critic's ``V(δ, δ̇)`` for observations ``(L, *, 4)``."""
        return torch.func.functional_call(self.critic, sub(state, "critic"), (self.inputs(obs),)).squeeze(-1)

    def critic_step(self, critic: State, t: Transition, final: Tensor) -> tuple[Tensor, State]:
        """The TD error ``Δ`` ``(L,)`` and the direction the critic's tuned parameters move along (scaled by αΔ):
        ``∂V(s)/∂φ``, for the consequents ``Φ̄(s)`` (FACL's semi-gradient)."""
        next_value = torch.func.functional_call(self.critic, critic, (self.inputs(t.next_obs),)).squeeze(-1)
        value, grads = self.critic.output_and_gradients(self.inputs(t.obs), critic)
        return one_step_td_error(t.reward, self.cfg.gamma, final, next_value, value), {
            k: grads[k] for k in self.trained}

    # ------------------------------------------------------------------ the protocol
    def begin_episode(self, state: State, mask: Tensor, episode: Tensor) -> State:
        state = episode_schedules(self.cfg, state, mask, episode, self.episodes)  # α, β: eqs. (38), (39)
        return geometric_schedules(self.cfg, state, mask, episode)

    def act(self, state: State, obs: Tensor, steps: Tensor) -> Tensor:
        u = self.u(state, obs)
        return u + state["noise_std"] * rng.normal(state["keys"], self.stream, steps, u.dtype)  # u' = u + n

    def learn(self, state: State, t: Transition) -> tuple[State, Tensor]:
        cfg = self.cfg
        final = t.terminated if cfg.bootstrap_on_truncation else t.terminated | t.truncated
        critic = sub(state, "critic")
        td_error, direction = self.critic_step(critic, t, final)
        update = t.active & torch.isfinite(td_error)  # a non-finite TD error is reported, never applied
        critic, _ = td_lambda(critic, direction, td_error, state["critic_lr"], 0.0, active=update)  # φ += αΔ·dir
        actor = sub(state, "actor")
        u, du = self.actor.output_and_gradients(self.inputs(t.obs), actor)
        noise = t.action - u  # u' − u
        if cfg.actor_update == "sign":
            signal = torch.sign(td_error * noise)
        else:
            signal = td_error * noise / state["noise_std"]
        actor, _ = td_lambda(actor, {k: du[k] for k in self.trained}, signal, state["actor_lr"], 0.0,
                             active=update)  # w += β · signal · ∂u/∂φ  (Φ̄ for the consequents)
        return {**state, **prefixed(critic, "critic"), **prefixed(actor, "actor")}, td_error

    def greedy(self, state: State, obs: Tensor) -> Tensor:
        return self.u(state, obs)
