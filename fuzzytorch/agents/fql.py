"""FQL: fuzzy Q-learning (Jouffe 1998, "Fuzzy inference system learning by reinforcement methods") for a
discrete action space.

A zero-order TSK on the whole observation whose rule ``i`` holds one q-value ``q[i, j]`` per action ``j`` (the
TSK's consequents, one output per action).  Per tick, for every learner at once, with ``φ_i(x)`` the rules'
normalised firing strengths (eq. (12) of the layers, :class:`fuzzytorch.nn.TSK`)::

    Q(x, a) = Σ_i φ_i(x) q[i, a]
    policy="vote" (Jouffe's action choice):
        c_i = argmax_j q[i, j], or with probability ε a uniformly random action     each rule's choice
        a = argmax_j Σ_i φ_i(x_t) [c_i = j]                                         the global action
        V(x) = Σ_i φ_i(x) max_j q[i, j]
    policy="q" (the default):
        a = argmax_j Q(x_t, j), or with probability ε a uniformly random action
        V(x) = max_j Q(x, j)
    Δ = r_{t+1} + γ V(x_{t+1}) − Q(x_t, a_t)          V(x_{t+1}) = 0 where the game terminated
    e ← γλ e + ∂Q(x_t, a_t)/∂q  (φ_i(x_t) at [i, a_t]);   q ← q + α Δ e           (fuzzytorch.optim.td_lambda)
    symmetry="q" (the game's mirror flips every observation and reverses the actions, e.g. CartPole's x → −x):
        Q(x, a) = ½ Σ_i φ_i(x) (q[i, a] + q[R−1−i, A−1−a])   (= Q(−x, A−1−a); ∂Q/∂q: the mean of the two gradients)

Jouffe's global action is the firing-weighted combination of the rules' choices; for a discrete set it is the
action with the largest firing-weighted vote (for two actions ±1, the sign of ``Σ_i φ_i c_i``).  Jouffe credits
each rule for its own choice; here every rule is credited for the action the game applied (``a_t``, which the
transition carries: a rule's own choice is a random draw that the learning step does not see), so ``Q`` is a
linear function of the q-values with the firing strengths as features and ``Δ`` a semi-gradient Q(λ) error.

How the defaults were chosen (CartPole-v1, 16 learners, 300 episodes, the final greedy controller's mean return
over Gymnasium's 100 seeded starts; the README's section has the table).  The vote decides by the rules'
preferences, not by how much they prefer, so near the upright state the central rule alone decides and the policy
cannot switch where it must: after 100 episodes (3 sets) its controllers had a median return of 61, against 195
for ``policy="q"`` after 300.  With 3 Gaussian sets per input (81 rules) 1 learner of 16 reached 475; with 5 (625
rules) 11 of 16 at α from 0.1 to 0.01, 13 of 16 (other seeds) at α from 0.03 to 0.003 (the default), 7-8 of 16 with the
velocities' sets over ±2 / ±2.5 instead of the observation space's ±3 / ±3.5.  The rest, not tuned: q-values
optimistic at ``1 / (1 − γ)`` (the return of a reward of 1 forever: every update lowers the tried action, so the
other is tried next), γ = 0.99 (a horizon of ~100 steps), λ = 0.8, ε from 0.1 to 0 linearly over the episodes
(the final controller is the greedy one), a time limit bootstrapped (it is not a state of the game).

CartPole's default (``conf/tuning/cartpole_fql.yaml``) adds ``symmetry="q"``.  Without it the final greedy
controllers swing from one evaluation to the next: scored every 25 episodes over Gymnasium's 100 starts (seeds 0-31,
eagerly), most learners alternate between 500 and 150-300 all through training, and the failing final ones drift
off one side of the track or let the pole fall to one side — a policy lopsided where the game is not.  Tied
under the mirror, every transition teaches both sides: on seeds 16-47 (disjoint from the 0-15 that the README
reports), 32 of 32 final controllers reached 475 (each of the last four evaluations, episodes 225-300, ≥ 496),
against 13 of 16 on seeds 16-31 without it.  The one other candidate tried there, q-values starting at 0 instead
of optimistic, reached 0 of 32 (greedy returns of 9: the first action tried rises and is never left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from fuzzytorch import rng
from fuzzytorch._checks import check_choice, check_range
from fuzzytorch.agents.base import Agent, State, Transition, prefixed, sub
from fuzzytorch.games.protocol import Box, Discrete
from fuzzytorch.nn import TSK
from fuzzytorch.optim import Traces, td_lambda

POLICIES = ("q", "vote")
SYMMETRIES = ("none", "q")


@dataclass
class FQLConfig:
    """Fuzzy Q-learning hyper-parameters (defaults: chosen on CartPole-v1, see the module docstring).

    Attributes:
        gamma, lam: discount γ and trace decay λ.
        lr_start, lr_end: α, linear in the episode from ``lr_start`` (episode 1) to ``lr_end`` (the last).
        epsilon_start, epsilon_end: each rule's chance of a uniformly random action, likewise.
        n_mfs: Gaussian sets per observation input, evenly spaced over the observation space's ranges
            (:meth:`~fuzzytorch.games.protocol.Box.ranges`), neighbours crossing at membership 0.5; the rule base
            has ``n_mfs ** inputs`` rules.
        policy: "q" (default): the global action is ε-greedy on ``Q(x, ·)`` itself, ``V(x) = max_a Q(x, a)``
            (Q(λ)-learning with the rules' firing strengths as features); "vote" (Jouffe's): each rule picks its
            own ε-greedy action and the global action is their firing-weighted vote, ``V(x) = Σ_i φ_i max_j
            q[i, j]``.
        initial_q: every q-value's start; ``None``: optimistic, ``1 / (1 − γ)`` (a reward of 1 every step
            forever).
        bootstrap_on_truncation: at the time limit, bootstrap from V(x') (the limit is not a state of the game);
            False treats it as terminal.
        max_rules: refuse a grid of more rules than this (see :class:`~fuzzytorch.nn.TSK`).
        symmetry: "none" (default), or "q": the Q-function is made symmetric under the game's mirror, which flips
            the sign of every observation and reverses the actions (CartPole: left <-> right),
            ``Q(x, a) = Q(−x, A−1−a)``: the q-values are tied in mirrored pairs (rule ``i``, action ``a``) ~ (rule
            ``R−1−i``, action ``A−1−a``) — on a grid whose sets are symmetric about 0 rule ``R−1−i`` is rule ``i``
            mirrored — and each update's gradient is the mean of the transition's and its mirror image's, so a
            learner learns both sides from either.
    """

    name: str = "fql"
    gamma: float = 0.99
    lam: float = 0.8
    lr_start: float = 0.03
    lr_end: float = 0.003
    epsilon_start: float = 0.1
    epsilon_end: float = 0.0
    n_mfs: int = 5
    policy: str = "q"
    initial_q: float | None = None
    bootstrap_on_truncation: bool = True
    max_rules: int = 4096
    symmetry: str = "none"

    def __post_init__(self) -> None:
        p = "method"
        check_range(p, "gamma", self.gamma, 0, 1, low_open=True, high_open=True)
        check_range(p, "lam", self.lam, 0, 1)
        for name in ("lr_start", "lr_end", "epsilon_start", "epsilon_end"):
            check_range(p, name, getattr(self, name), 0, 1)
        check_range(p, "n_mfs", self.n_mfs, 1, 100)
        check_choice(p, "policy", self.policy, POLICIES)
        check_choice(p, "symmetry", self.symmetry, SYMMETRIES)
        check_range(p, "max_rules", self.max_rules, 1, None)
        if self.initial_q is not None and not math.isfinite(self.initial_q):
            raise ValueError(f"{p}.initial_q must be a finite number or null, got {self.initial_q!r}")

    @property
    def initial_value(self) -> float:
        """The q-values' start: ``initial_q``, or ``1 / (1 − γ)``."""
        return 1.0 / (1.0 - self.gamma) if self.initial_q is None else float(self.initial_q)


def linear_schedule(start: float, end: float, episode: Tensor, episodes: int) -> Tensor:
    """``start`` at episode 1, ``end`` from episode ``episodes`` on, linear in between (``(L,)`` float)."""
    progress = ((episode - 1) / max(episodes - 1, 1)).clamp(0.0, 1.0)
    return start + (end - start) * progress


class FQLAgent(Agent):
    """Fuzzy Q-learning for ``learners`` independent learners of one role with a discrete action space.

    State (``self.state()``): ``fis.*`` (the TSK: its sets, fixed, and its consequents, the q-values ``(L, R,
    A)``), ``trace.consequents`` (their eligibility traces), ``lr`` (α), ``epsilon`` (ε) and ``keys``.

    Args:
        cfg: hyper-parameters.
        learners: number of learners ``L``.
        keys: per-learner random keys ``(L,)`` (:func:`fuzzytorch.rng.learner_keys`).
        episodes: the episodes of the schedules of α and ε.
        observation_space: the role's observations: one input per name, its sets over :meth:`Box.ranges`.
        action_space: the role's ``Discrete`` actions.
        stream: the role's exploration stream; each rule's ε draw uses the role's
            :data:`~fuzzytorch.rng.EPSILON_GREEDY` stream, its random action the
            :data:`~fuzzytorch.rng.RANDOM_ACTION` stream (:func:`fuzzytorch.rng.stream_for`), counter
            ``steps · R + rule``.

    Shape:
        - ``act``: observations ``(L, n_obs)`` -> actions ``(L,)`` int64; ``greedy``: ``(L, *, n_obs)`` ->
          ``(L, *)``.

    Examples::

        >>> from fuzzytorch.games.classic import CartPole
        >>> game = CartPole()
        >>> agent = FQLAgent(FQLConfig(), 2, rng.learner_keys(0, 2), 100, game.observation_space("agent"),
        ...                  game.action_space("agent"))
        >>> agent.fis.consequents.shape  # (L, 5 ** 4 rules, 2 actions)
        torch.Size([2, 625, 2])
        >>> agent.greedy(agent.state(), torch.zeros(2, 5, 4, dtype=torch.float64)).shape
        torch.Size([2, 5])
    """

    learns = True
    controller_prefixes = ("fis.",)

    def __init__(self, cfg: FQLConfig, learners: int, keys: Tensor, episodes: int, observation_space: Box,
                 action_space: Discrete, dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu",
                 stream: int = rng.EXPLORATION) -> None:
        super().__init__(learners)
        if not isinstance(action_space, Discrete):
            raise ValueError(f"fql needs a Discrete action space, got {type(action_space).__name__}")
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
            raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
        self.cfg = cfg
        self.episodes = episodes
        self.n_actions = action_space.n
        self.epsilon_stream = rng.stream_for(stream, rng.EPSILON_GREEDY)
        self.action_stream = rng.stream_for(stream, rng.RANDOM_ACTION)
        names = list(observation_space.names)
        rules = cfg.n_mfs ** len(names)
        self.fis = TSK(len(names), self.n_actions, cfg.n_mfs, learners=learners, ranges=observation_space.ranges(),
                       consequents=torch.full((rules, self.n_actions), cfg.initial_value, dtype=torch.float64),
                       input_names=names, output_names=list(action_space.names or
                                                             (f"q{j}" for j in range(self.n_actions))),
                       max_rules=cfg.max_rules, dtype=dtype, device=device)
        if cfg.symmetry == "q":
            centers = self.fis.antecedent.centers.detach()  # (L, N, M): rule R-1-i is rule i mirrored only if
            if not torch.allclose(centers, -centers.flip(-1), atol=1e-12):  # each input's sets are symmetric
                raise ValueError("method.symmetry=q needs every input's sets symmetric about 0 (ranges [-a, a]), "
                                 f"got ranges {observation_space.ranges()}")
        self.trace = Traces([("consequents", self.fis.consequents)])
        zeros = torch.zeros(learners, dtype=dtype, device=device)
        self.register_buffer("keys", keys.to(device=device, dtype=torch.int64).view(learners).clone())
        self.register_buffer("lr", zeros + cfg.lr_start)  # α
        self.register_buffer("epsilon", zeros + cfg.epsilon_start)  # ε
        self.register_buffer("_rule_ids", torch.arange(rules, device=device), persistent=False)

    def extra_repr(self) -> str:
        c = self.cfg
        return (f"learners={self.learners}, rules={self.fis.n_rules}, actions={self.n_actions}, gamma={c.gamma}, "
                f"lam={c.lam}")

    # ------------------------------------------------------------------ the fuzzy Q-function
    def firing(self, state: State, obs: Tensor) -> Tensor:
        """The normalised firing strengths ``φ(x)`` ``(L, *, R)`` of observations ``(L, *, n_obs)`` (eqs. (10)–(12)
        of the layers, with the state's sets)."""
        sets = {"centers": state["fis.antecedent.centers"], "sigmas": state["fis.antecedent.sigmas"]}
        return self.fis.rules.normalized(torch.func.functional_call(self.fis.antecedent, sets, (obs,)))

    def q_values(self, state: State, firing: Tensor) -> Tensor:
        """``Q(x, ·) = Σ_i φ_i(x) q[i, ·]`` ``(L, *, A)`` from the firing strengths ``(L, *, R)``."""
        return torch.einsum("l...r,lra->l...a", firing, state["fis.consequents"])

    def _vote(self, firing: Tensor, choices: Tensor) -> Tensor:
        """The global action: the one with the largest firing-weighted vote of the rules' choices ``(L, R)``."""
        onehot = torch.nn.functional.one_hot(choices, self.n_actions).to(firing.dtype)
        return torch.einsum("l...r,lra->l...a", firing, onehot).argmax(-1)

    # ------------------------------------------------------------------ the protocol
    def begin_episode(self, state: State, mask: Tensor, episode: Tensor) -> State:
        cfg = self.cfg
        i = episode.to(state["lr"].dtype)
        trace = state["trace.consequents"]
        return {**state,
                "lr": torch.where(mask, linear_schedule(cfg.lr_start, cfg.lr_end, i, self.episodes), state["lr"]),
                "epsilon": torch.where(mask, linear_schedule(cfg.epsilon_start, cfg.epsilon_end, i, self.episodes),
                                       state["epsilon"]),
                "trace.consequents": torch.where(mask.view(-1, 1, 1), torch.zeros_like(trace), trace)}  # e_0 = 0

    def act(self, state: State, obs: Tensor, steps: Tensor) -> Tensor:
        q, epsilon = state["fis.consequents"], state["epsilon"].view(-1, 1)
        firing = self.firing(state, obs)
        per_rule = self.cfg.policy == "vote"
        counter = steps.view(-1, 1) * q.shape[1] + self._rule_ids if per_rule else steps.view(-1, 1)
        u = rng.uniform(state["keys"].view(-1, 1), self.epsilon_stream, counter, q.dtype)  # (L, R) or (L, 1)
        # u < ε explores, and then u / ε is uniform on (0, 1): it picks the random action too (one draw, not two)
        random = (u / epsilon.clamp_min(torch.finfo(q.dtype).tiny) * self.n_actions).to(torch.int64)
        random = random.clamp_max(self.n_actions - 1)
        if per_rule:
            return self._vote(firing, torch.where(u < epsilon, random, q.argmax(-1)))  # each rule ε-greedy
        return torch.where(u < epsilon, random, self.q_values(state, firing).argmax(-1, keepdim=True)).squeeze(-1)

    def learn(self, state: State, t: Transition) -> tuple[State, Tensor]:
        cfg = self.cfg
        q = state["fis.consequents"]
        firing = self.firing(state, torch.stack((t.obs, t.next_obs), dim=1))  # (L, 2, R): x_t and x_{t+1}
        action = torch.nn.functional.one_hot(t.applied.to(torch.int64), self.n_actions).to(q.dtype)  # (L, A)
        q_sa = (self.q_values(state, firing[:, 0]) * action).sum(-1)  # Q(x_t, a_t)
        if cfg.policy == "vote":
            next_value = (firing[:, 1] * q.max(-1).values).sum(-1)  # V(x_{t+1}) = Σ_i φ_i max_j q[i, j]
        else:
            next_value = self.q_values(state, firing[:, 1]).max(-1).values  # max_a Q(x_{t+1}, a)
        final = t.terminated if cfg.bootstrap_on_truncation else t.terminated | t.truncated
        td_error = t.reward + cfg.gamma * torch.where(final, torch.zeros_like(next_value), next_value) - q_sa
        grad = firing[:, 0].unsqueeze(-1) * action.unsqueeze(1)  # ∂Q(x_t, a_t)/∂q: φ_i(x_t) at [i, a_t]
        if cfg.symmetry == "q":  # Q(x, a) = ½ Σ_i φ_i(x) (q[i, a] + q[R−1−i, A−1−a]): its gradient
            grad = 0.5 * (grad + grad.flip(1, 2))
        update = t.active & torch.isfinite(td_error)  # a non-finite TD error is reported, never applied
        params, traces = td_lambda({"consequents": q}, {"consequents": grad}, td_error, state["lr"],
                                   cfg.gamma * cfg.lam, traces=sub(state, "trace"), active=update)
        return {**state, **prefixed(params, "fis"), **prefixed(traces, "trace")}, td_error

    def greedy(self, state: State, obs: Tensor) -> Tensor:
        firing = self.firing(state, obs)
        if self.cfg.policy == "vote":
            return self._vote(firing, state["fis.consequents"].argmax(-1))
        return self.q_values(state, firing).argmax(-1)
