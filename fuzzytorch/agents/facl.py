"""FACL: the fuzzy actor–critic learning of Givigi, Schwartz & Lu (J. Intell. Robot. Syst., 2010).

As the authors' later description and code give it.  Actor: QLFIS's fuzzy controller, a zero-order TSK
``u(δ, δ̇)`` (9 rules, :func:`~fuzzytorch.agents.actor_critic.build_fuzzy_actor`).  Critic: a zero-order TSK of the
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
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from fuzzytorch._checks import check_choice
from fuzzytorch.agents.actor_critic import (
    FuzzyActorCritic,
    FuzzyActorCriticConfig,
    build_fuzzy_actor,
    check_observed,
    exploration_signal,
)
from fuzzytorch.agents.base import State, Transition, prefixed, sub
from fuzzytorch.optim import td_lambda

ACTOR_UPDATES = ("sign", "linear")


@dataclass
class FACLConfig(FuzzyActorCriticConfig):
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
        (the fuzzy actor–critic's): γ, α (``critic_lr_*``) and β (``actor_lr_*``) and their schedules, σ
            (``exploration_*``), ``bootstrap_on_truncation``, the sets and the initial consequents:
            :class:`~fuzzytorch.agents.actor_critic.FuzzyActorCriticConfig` (the critic's inputs and sets are the
            actor's).
        tune_inputs: also tune both systems' centres and widths (default False: consequents only).
        actor_update: "sign" or "linear".
        inputs, ranges: the observations both systems see and the spans of their initial sets, as in
            :class:`~fuzzytorch.agents.qlfis.QLFISConfig`.
    """

    name: str = "facl"
    tune_inputs: bool = False
    actor_update: str = "sign"
    inputs: list[str] | None = None
    ranges: dict[str, list[float]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        super().__post_init__()
        check_observed(self.inputs, self.ranges)
        check_choice("method", "actor_update", self.actor_update, ACTOR_UPDATES)


class FACLAgent(FuzzyActorCritic):
    """FACL for ``learners`` independent learners of one role (pursuer or evader).

    State (``self.state()``): the fuzzy actor–critic's (``actor.*``, ``critic.*``, ``critic_lr`` (α),
    ``actor_lr`` (β), ``noise_std`` (σ), ``keys``: :class:`~fuzzytorch.agents.actor_critic.FuzzyActorCritic`),
    each ``(L, …)``.  No trace.

    Args: as :class:`~fuzzytorch.agents.actor_critic.FuzzyActorCritic` (``cfg`` a :class:`FACLConfig`;
    ``max_steer`` unused: the critic sees no action, and the game clips the actor).

    Shape:
        - ``act``: observations ``(L, 4)`` -> actions ``(L,)``; ``greedy``: ``(L, *, 4)`` -> ``(L, *)``.

    Examples::

        >>> from fuzzytorch import rng
        >>> agent = FACLAgent(FACLConfig(), learners=4, keys=rng.learner_keys(0, 4), max_steer=0.5, episodes=100)
        >>> agent.greedy(agent.state(), torch.zeros(4, 6, 4, dtype=torch.float64)).shape
        torch.Size([4, 6])
    """

    def build_critic(self, keys: Tensor, dtype: torch.dtype, device: torch.device | str) -> nn.Module:
        """A zero-order TSK of ``V`` on the actor's inputs with the actor's initial sets, consequents 0."""
        return build_fuzzy_actor(dataclasses.replace(self.cfg, initial_consequents=0.0), self.learners, dtype,
                                 device, output_name="V", inputs=self.inputs)

    # ------------------------------------------------------------------ the critic
    def value(self, state: State, obs: Tensor) -> Tensor:
        """The critic's ``V(δ, δ̇)`` for observations ``(L, *, 4)``."""
        return self.critic.output(self.inputs(obs), sub(state, "critic")).squeeze(-1)

    def critic_step(self, critic: State, t: Transition) -> tuple[Tensor, State]:
        """The TD error ``Δ`` ``(L,)`` and the direction the critic's tuned parameters move along (scaled by αΔ):
        ``∂V(s)/∂φ``, for the consequents ``Φ̄(s)`` (FACL's semi-gradient)."""
        next_value = self.critic.output(self.inputs(t.next_obs), critic).squeeze(-1)
        value, grads = self.critic.output_and_gradients(self.inputs(t.obs), critic)
        return self.td_target(t, next_value) - value, {k: grads[k] for k in self.critic_trained}

    # ------------------------------------------------------------------ the protocol
    def learn(self, state: State, t: Transition) -> tuple[State, Tensor]:
        critic = sub(state, "critic")
        td_error, direction = self.critic_step(critic, t)
        update = self.updating(t, td_error)
        critic, _ = td_lambda(critic, direction, td_error, state["critic_lr"], 0.0, active=update)  # φ += αΔ·dir
        u, du = self.actor_output_and_gradients(state, t.obs)
        signal = exploration_signal(td_error, t.action, u, state["noise_std"], sign=self.cfg.actor_update == "sign")
        actor = self.actor_step(state, du, signal, update)  # w += β · signal · ∂u/∂φ  (Φ̄ for the consequents)
        return {**state, **prefixed(critic, "critic"), **prefixed(actor, "actor")}, td_error
