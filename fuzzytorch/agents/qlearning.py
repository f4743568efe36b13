"""Tabular Q(λ)-learning: the "Q(λ)-learning only" baseline of Desouky & Schwartz (2011), §6.3.

The state (δ, δ̇) is discretised into bins, the steering angle into a few evenly spaced actions, and each learner
keeps its own Q table ``(L, n_delta, n_delta_dot, n_actions)`` with an eligibility trace of the same shape.  Per
tick, for every learner at once (no Python loop over learners):

    a_t = ε-greedy(Q(s_t, ·)),  ε = 0.1 / i                               eq. (41)
    Δ = r_{t+1} + γ max_a Q(s_{t+1}, a) − Q(s_t, a_t)                     eq. (5)
    e ← γλ e (Watkins: e ← 0 when a_t was exploratory);  e(s_t, a_t) ← 1   eq. (6), replacing traces
    Q ← Q + α Δ e,  α = (1/i)^0.7                                         eqs. (7), (40)

with ``i`` the episode.  Peng's Q(λ) (Peng & Williams 1996, the paper's ref. [43]) is the ``peng`` variant.

The trace is sparse: with γλ = 0.15 an entry not visited for n ticks holds at most (γλ)^n (times 1/(1 − γλ) for
accumulating traces), below float64's eps after 19 ticks.  Each learner keeps the K most recently visited entries
(their flat cells and values, :func:`trace_capacity`) instead of the whole table; an entry is dropped only when K
more recent ones are live, so its value is below eps times the current entry's, and the numbers are those of the
dense trace to float rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from fuzzytorch import rng
from fuzzytorch._checks import check_choice, check_range
from fuzzytorch.agents.base import Agent, State, Transition


@dataclass
class QLearningConfig:
    """Tabular Q(λ) hyper-parameters; the defaults are the paper's §6.3 where it gives them, else our choices.

    The paper gives γ, λ, α and ε (below) and says "the number of plays in each episode [is] 6000"; every
    method here plays the same game, which ends after 600 steps (60 s, §6.1), so that number does not apply.

    Attributes:
        gamma, lam: discount γ and trace decay λ (§6.3: 0.5, 0.3).
        alpha_power: α = (1/i)^alpha_power, eq. (40) (0.7); 0 keeps α = 1.
        epsilon: ε = epsilon / i, eq. (41) (0.1): the chance of a uniformly random action instead of the greedy
            one.
        variant: which Q(λ) (the paper does not say):
            "watkins" (default): Watkins's Q(λ), the textbook one (Sutton & Barto 1998, §7.6): the traces are cut
            to 0 after an exploratory action, so only greedy experience is backed up.  An action counts as
            greedy when its value ties the maximum of the table it was chosen with.
            "peng": Peng & Williams's (1996) incremental Q(λ): no cut; the pairs in the trace are moved by
            r + γ V(s') − V(s) with V(s) = max_a Q(s, a), the current pair by the one-step error Δ.
            "naive": traces decay by γλ and are never cut (the reading of eq. (6) used for the fuzzy critic).
        traces: "replacing" (default): a visit sets e(s, a) = 1 and clears the traces of the state's other
            actions (Singh & Sutton 1996); with α = 1 in episode 1 and a learner that sits in one bin for many
            ticks, an accumulating trace would grow to 1/(1 − γλ) and overshoot its target.  "accumulating":
            e(s, a) += 1.
        delta_bins, delta_limit: δ (rad) in ``delta_bins`` equal bins over [−delta_limit, delta_limit]
            (15 over [−π, π]: 0.42 rad wide, one centred on δ = 0).
        delta_dot_bins, delta_dot_limit: δ̇ (rad/s) in ``delta_dot_bins`` equal bins over ±delta_dot_limit
            (5 over [−2, 2]: the pursuer turns at up to 3.6 rad/s, so δ̇ mostly tells which way it is turning).
            Bins are half-open, [e_k, e_{k+1}): a value exactly on an edge goes to the bin above it; values beyond
            the outer edges go to the outer bins.
        actions: the number of steering angles, evenly spaced over [−u_max, u_max] (7: 0 is one of them).
            Ties between greedy actions go to the smallest |u| (driving straight when nothing is known).
        initial_q: initial value of every table entry.
        bootstrap_on_truncation: at the 60 s time limit, bootstrap from max_a Q(s', a) (the limit is not a
            terminal state of the game); False treats it as terminal.
    """

    name: str = "qlearning"
    gamma: float = 0.5
    lam: float = 0.3
    alpha_power: float = 0.7
    epsilon: float = 0.1
    variant: str = "watkins"
    traces: str = "replacing"
    delta_bins: int = 15
    delta_limit: float = math.pi
    delta_dot_bins: int = 5
    delta_dot_limit: float = 2.0
    actions: int = 7
    initial_q: float = 0.0
    bootstrap_on_truncation: bool = True
    trace_entries: int = 0

    def __post_init__(self) -> None:
        p = "method"
        check_range(p, "gamma", self.gamma, 0, 1, low_open=True)
        check_range(p, "lam", self.lam, 0, 1)
        check_range(p, "alpha_power", self.alpha_power, 0, None)
        check_range(p, "epsilon", self.epsilon, 0, 1)
        check_choice(p, "variant", self.variant, ("watkins", "peng", "naive"))
        check_choice(p, "traces", self.traces, ("replacing", "accumulating"))
        check_range(p, "delta_bins", self.delta_bins, 1, 10_000)
        check_range(p, "delta_dot_bins", self.delta_dot_bins, 1, 10_000)
        check_range(p, "actions", self.actions, 2, 10_000)
        check_range(p, "trace_entries", self.trace_entries, 0, 10**9)
        for name in ("delta_limit", "delta_dot_limit"):
            check_range(p, name, getattr(self, name), 0, None, low_open=True)
        if not math.isfinite(self.initial_q):
            raise ValueError(f"{p}.initial_q must be finite, got {self.initial_q!r}")


def inner_edges(bins: int, limit: float, dtype: torch.dtype, device: torch.device | str) -> Tensor:
    """The ``bins − 1`` edges between ``bins`` equal bins over ``[−limit, limit]`` (the outer ones are open)."""
    return torch.linspace(-limit, limit, bins + 1, dtype=dtype, device=device)[1:-1]


def trace_capacity(decay: float, accumulating: bool, dtype: torch.dtype, cells: int) -> int:
    """The live entries a trace needs so that every dropped entry is below ``eps`` of ``dtype`` relative to the
    current one (whose trace is at least 1).

    An entry last visited ``n`` ticks ago holds at most ``decay ** n · peak`` (``peak``: 1 for replacing traces,
    ``1 / (1 − decay)`` for accumulating ones).  Of K + 1 distinct entries at most one was last visited at each
    tick, so the oldest holds at most ``decay ** K · peak``; evicting the smallest of them drops no more than that.
    Returns the smallest K with ``decay ** K · peak < eps``, at least 1 and at most ``cells`` (the whole table).

    Examples::

        >>> trace_capacity(0.5 * 0.3, False, torch.float64, 525)
        19
    """
    if decay == 0.0:
        return 1
    if decay >= 1.0:
        return cells
    peak = 1.0 / (1.0 - decay) if accumulating else 1.0
    k = math.floor(math.log(torch.finfo(dtype).eps / peak) / math.log(decay)) + 1
    return max(1, min(k, cells))


def bin_index(x: Tensor, edges: Tensor) -> Tensor:
    """The bin of each value: ``k`` for ``edges[k−1] <= x < edges[k]``; below the first edge 0, from the last on
    ``len(edges)`` (NaN too).  ``torch.bucketize(x, edges, right=True)``, as a count of the edges not above ``x``:
    compiled, a few comparisons fused into the tick instead of a library call per input."""
    return (~(x.unsqueeze(-1) < edges.to(x.dtype))).sum(-1)


class QLearningAgent(Agent):
    """Tabular Q(λ) for ``learners`` independent learners of one role.

    Args:
        cfg: hyper-parameters.
        learners: number of learners ``L``.
        keys: per-learner random keys ``(L,)`` (:func:`fuzzytorch.rng.learner_keys`).
        max_steer: the role's steering limit u_max (the actions span ``[−u_max, u_max]``).
        episodes: the number of episodes (unused: α and ε depend on the episode only, eqs. (40)–(41)).
        stream: the role's exploration stream (:func:`fuzzytorch.rng.role_stream`); ε draws use the role's
            :data:`~fuzzytorch.rng.EPSILON_GREEDY` stream, random actions its :data:`~fuzzytorch.rng.RANDOM_ACTION`
            stream (:func:`fuzzytorch.rng.stream_for`).

    Shape:
        - ``q``: ``(L, delta_bins, delta_dot_bins, actions)``.
        - ``eligibility``, ``eligibility_index``: ``(L, K)``, the values of the K live trace entries and their flat
          cells ``s · actions + a`` (``cfg.trace_entries``); when K covers the table, ``eligibility`` is the dense
          ``(L, delta_bins, delta_dot_bins, actions)`` and the cells are every cell in order.
        - ``act``: obs ``(L, 4)``, steps ``(L,)`` -> steering ``(L,)``; ``greedy``: ``(L, *, 4) -> (L, *)``.

    State: ``q``, ``eligibility``, ``eligibility_index``, ``alpha`` (eq. (40)), ``epsilon`` (eq. (41)) and ``keys``.

    Examples::

        >>> agent = QLearningAgent(QLearningConfig(), 2, rng.learner_keys(0, 2), max_steer=0.5, episodes=10)
        >>> state = agent.begin_episode(agent.state(), torch.ones(2, dtype=torch.bool), torch.ones(2).long())
        >>> agent.act(state, torch.zeros(2, 4, dtype=torch.float64), torch.zeros(2, dtype=torch.int64))
        tensor([0., 0.], dtype=torch.float64)
    """

    learns = True
    controller_prefixes = ("q",)  # a tabular learner's controller is its greedy policy: the table

    def __init__(self, cfg: QLearningConfig, learners: int, keys: Tensor, max_steer: float, episodes: int,
                 dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu",
                 stream: int = rng.EXPLORATION) -> None:
        super().__init__(learners)
        self.cfg = cfg
        self.episodes = episodes
        self.stream = stream
        self.epsilon_stream = rng.stream_for(stream, rng.EPSILON_GREEDY)
        self.action_stream = rng.stream_for(stream, rng.RANDOM_ACTION)
        shape = (learners, cfg.delta_bins, cfg.delta_dot_bins, cfg.actions)
        self.register_buffer("q", torch.full(shape, cfg.initial_q, dtype=dtype, device=device))
        cells = math.prod(shape[1:])
        self.trace_entries = cfg.trace_entries or trace_capacity(
            cfg.gamma * cfg.lam, cfg.traces == "accumulating", dtype, cells)
        self.trace_entries = min(self.trace_entries, cells)
        dense = self.trace_entries == cells
        self.register_buffer("eligibility", torch.zeros(shape if dense else (learners, self.trace_entries),
                                                        dtype=dtype, device=device))
        # distinct cells from the start (a slot is reused only for a cell not already live): the updates of the
        # K entries never collide
        self.register_buffer("eligibility_index", torch.arange(self.trace_entries, device=device).expand(
            learners, -1).clone())
        self.register_buffer("alpha", torch.ones(learners, dtype=dtype, device=device))  # eq. (40)
        self.register_buffer("epsilon", torch.full((learners,), cfg.epsilon, dtype=dtype, device=device))  # (41)
        self.register_buffer("keys", keys.to(device=device, dtype=torch.int64).view(learners).clone())
        # Constants (not state): the bins and the actions.
        constant = {"persistent": False}
        self.register_buffer("delta_edges", inner_edges(cfg.delta_bins, cfg.delta_limit, dtype, device), **constant)
        self.register_buffer("delta_dot_edges", inner_edges(cfg.delta_dot_bins, cfg.delta_dot_limit, dtype, device),
                             **constant)
        n = cfg.actions - 1  # (2k − n) / n: exactly symmetric, with an exact 0 when the count is odd
        k = torch.arange(cfg.actions, dtype=dtype, device=device)
        self.register_buffer("steering", max_steer * (2 * k - n) / n, **constant)
        self.register_buffer("_midpoints", (self.steering[1:] + self.steering[:-1]) / 2, **constant)
        # Greedy ties go to the smallest |u|: the table is searched in this order (a stable sort of |u|).
        self.register_buffer("_tie_order", torch.sort(self.steering.abs(), stable=True).indices, **constant)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        # a checkpoint written with the dense trace (no cells) keeps its K largest entries: by the bound of
        # trace_capacity the others are below eps of the current one
        dense, cells = state_dict.get(prefix + "eligibility"), prefix + "eligibility_index"
        if dense is not None and cells not in state_dict:
            values, index = dense.reshape(dense.shape[0], -1).topk(self.trace_entries, dim=1)
            if self.eligibility.shape[1:] == dense.shape[1:]:  # dense here too: every cell, in order
                values, index = dense, self.eligibility_index.clone()
            state_dict[prefix + "eligibility"], state_dict[cells] = values, index
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def __repr__(self) -> str:
        c = self.cfg
        return (f"{type(self).__name__}(learners={self.learners}, table={tuple(self.q.shape[1:])}, "
                f"variant={c.variant!r}, traces={c.traces!r}, gamma={c.gamma}, lam={c.lam}, "
                f"trace_entries={self.trace_entries})")

    # ------------------------------------------------------------------ discretisation
    def state_index(self, obs: Tensor) -> Tensor:
        """The flat table row ``i · delta_dot_bins + j`` of each observation ``(*, 4)`` -> ``(*)``."""
        i = bin_index(obs[..., 0], self.delta_edges)
        j = bin_index(obs[..., 1], self.delta_dot_edges)
        return i * self.cfg.delta_dot_bins + j

    def action_index(self, steering: Tensor) -> Tensor:
        """The index of the table action nearest to each steering angle."""
        return bin_index(steering, self._midpoints)

    def _rows(self, q: Tensor, obs: Tensor) -> Tensor:
        """``Q(s, ·)`` for observations ``(L, *, 4)`` -> ``(L, *, actions)``."""
        L = q.shape[0]
        table = q.reshape(L, -1, self.cfg.actions)
        s = self.state_index(obs).reshape(L, -1)
        rows = table.gather(1, s.unsqueeze(-1).expand(-1, -1, self.cfg.actions))
        return rows.reshape(*obs.shape[:-1], self.cfg.actions)

    def _greedy(self, rows: Tensor) -> Tensor:
        return self._tie_order[rows[..., self._tie_order].argmax(-1)]

    # ------------------------------------------------------------------ the protocol
    def begin_episode(self, state: State, mask: Tensor, episode: Tensor) -> State:
        i = episode.to(state["alpha"].dtype)
        return {**state,
                "alpha": torch.where(mask, i.pow(-self.cfg.alpha_power), state["alpha"]),  # eq. (40)
                "epsilon": torch.where(mask, self.cfg.epsilon / i, state["epsilon"]),  # eq. (41)
                "eligibility": torch.where(mask.view(-1, *[1] * (state["eligibility"].dim() - 1)), 0.0,
                                           state["eligibility"])}  # e_0 = 0, eq. (6)

    def act(self, state: State, obs: Tensor, steps: Tensor) -> Tensor:
        keys = state["keys"]
        greedy = self._greedy(self._rows(state["q"], obs))
        explore = rng.uniform(keys, self.epsilon_stream, steps, obs.dtype) < state["epsilon"]  # ε-greedy, eq. (41)
        random = rng.randint(keys, self.action_stream, steps, self.cfg.actions)
        return self.steering[torch.where(explore, random, greedy)]

    def learn(self, state: State, t: Transition) -> tuple[State, Tensor]:
        cfg, L = self.cfg, self.learners
        q = state["q"].reshape(L, -1, cfg.actions)
        s = self.state_index(t.obs)
        a = self.action_index(t.action)
        q_s = q.gather(1, s.view(L, 1, 1).expand(-1, 1, cfg.actions)).squeeze(1)  # Q(s_t, ·)
        q_sa = q_s.gather(1, a.view(L, 1)).squeeze(1)
        v_s = q_s.max(1).values
        v_next = self._rows(state["q"], t.next_obs).max(-1).values
        final = t.terminated if cfg.bootstrap_on_truncation else t.terminated | t.truncated
        target = t.reward + cfg.gamma * torch.where(final, torch.zeros_like(v_next), v_next)
        td_error = target - q_sa  # eq. (5)

        # The decay that follows step t − 1, applied now that a_t is known: Watkins cuts after a non-greedy a_t.
        decay = torch.full_like(td_error, cfg.gamma * cfg.lam)
        if cfg.variant == "watkins":
            decay = torch.where(q_sa >= v_s, decay, torch.zeros_like(decay))
        cells, e = state["eligibility_index"], state["eligibility"].reshape(L, -1)
        decayed = e * decay.view(L, 1)
        first = (s * cfg.actions).view(L, 1)
        in_row = (cells >= first) & (cells < first + cfg.actions)  # the live entries of s_t's row (no division)
        # (s_t, a_t)'s slot: its own if live, else the smallest decayed value's (Peng's update still reads the row)
        cell = (s * cfg.actions + a).view(L, 1)
        match = cells == cell
        found = match.any(1, keepdim=True)
        slot = torch.where(found, match.to(torch.int8).argmax(1, keepdim=True), decayed.argmin(1, keepdim=True))
        at = torch.arange(cells.shape[1], device=cells.device) == slot
        new_cells = torch.where(at, cell, cells)
        decayed = torch.where(at & ~found, 0.0, decayed)  # a new entry starts from 0 (the evicted value is dropped)
        pair = at.to(e.dtype)  # 1 at (s_t, a_t)
        if cfg.traces == "replacing":
            visited = (at | in_row).to(e.dtype)  # 1 on the row of s_t
            new_e = decayed * (1 - visited) + pair
        else:
            new_e = decayed + pair
        alpha = state["alpha"].view(L, 1)
        if cfg.variant == "peng":
            td_greedy = target - v_s  # r + γ V(s') − V(s)
            step = alpha * (td_greedy.view(L, 1) * decayed + td_error.view(L, 1) * pair)
        else:
            step = alpha * td_error.view(L, 1) * new_e  # eq. (7)

        update = (t.active & torch.isfinite(td_error)).view(L, 1)  # a non-finite TD error is never applied
        # index_put rather than scatter_add: compiled in place (the engine updates a large leaf where it lies), inductor
        # writes the K sums into the table itself instead of a copy of it; the K cells are distinct, so each is one add
        rows = torch.arange(L, device=cells.device).view(L, 1).expand_as(new_cells)
        new_q = q.reshape(L, -1).index_put((rows, new_cells), torch.where(update, step, 0.0), accumulate=True)
        return {**state, "q": new_q.view(state["q"].shape),
                "eligibility": torch.where(update, new_e, e).view(state["eligibility"].shape),
                "eligibility_index": torch.where(update, new_cells, cells)}, td_error

    def greedy(self, state: State, obs: Tensor) -> Tensor:
        return self.steering[self._greedy(self._rows(state["q"], obs))]

