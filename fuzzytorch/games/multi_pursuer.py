"""Several pursuers against one faster evader (Awheda & Schwartz, J. Intell. Robot. Syst. 2016), on the game protocol.

Point robots with heading control, ``ẋ = v cos u, ẏ = v sin u`` (the heading ``u`` is the action, applied at
once), steps of ``T`` = 0.1 s, 200 steps a game.  ``n`` pursuers at speed ``v_p`` = 1 against an evader at
``v_e`` = 1.4; capture when a pursuer is within 0.5 m.  A pursuer can capture (its *feasibility*) when, with
``β = wrap(LOS(E→P) − θ_E)``, ``|(v_e/v_p) sin β| < 1`` and ``|β| < π/2``; its intercept heading is then
``LOS(P→E) + asin((v_e/v_p) sin β)`` (:func:`intercept`).  The game ends at a capture (*terminated*), or when no
pursuer can capture (an escape) or after 200 steps (*truncated*: the trainer counts terminations as captures).

Every tensor holds the pursuers in one dim, ``(L, n, …)``: the rules are batched over learners and pursuers alike, with
no loop over either and no branch on a tensor value; the protocol's per-role dictionaries are views of those tensors
(``pursuer_0 … pursuer_{n−1}``, ``evader``).  Each pursuer sees ``(dx, dy, evader_heading)``: the evader's position
relative to its own and the evader's heading (``frame="line_of_sight"``: ``(distance, beta)``, steering relative to the
line of sight); the evader sees ``(dx, dy, heading)``, its position relative to the nearest pursuer and its own heading.

Example:
    >>> game = MultiPursuerGame(pursuers=3, start="matlab")
    >>> state = game.reset(rng.learner_keys(0, 2), torch.zeros(2, dtype=torch.int64))
    >>> feasible, heading = intercept(state.pursuers[..., :2], state.evader[..., :2], state.evader[..., 2], 1.4)
    >>> feasible[0].tolist()
    [False, True, False]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor

from fuzzytorch import rng
from fuzzytorch._checks import check_choice, check_range
from fuzzytorch.games.core import wrap_angle
from fuzzytorch.games.evaluation import Played, play_games
from fuzzytorch.games.protocol import Box, StepResult

# The starts of the definition (three pursuers, the evader at the origin heading 0.4 rad, every pursuer heading 0).
MATLAB_PURSUERS = ((-5.0, 5.0), (10.0, 10.0), (0.0, -5.0))
MATLAB_EVADER_HEADING = 0.4
STARTS = ("ring", "matlab")
FRAMES = ("absolute", "line_of_sight")
EVADER = "evader"
PURSUER_NAMES = {"absolute": ("dx", "dy", "evader_heading"), "line_of_sight": ("distance", "beta")}
EVADER_NAMES = ("dx", "dy", "heading")


class MultiPursuerState(NamedTuple):
    """The games ``(L,)``: ``pursuers`` ``(L, n, 3)`` and ``evader`` ``(L, 3)`` as ``(x, y, heading)``, and the
    steps played ``(L,)`` int64."""

    pursuers: Tensor
    evader: Tensor
    steps: Tensor


def line_of_sight(origin: Tensor, target: Tensor) -> Tensor:
    """The angle ``atan2`` of ``target − origin`` (positions ``(…, 2)``): ``LOS(origin → target)``."""
    d = target - origin
    return torch.atan2(d[..., 1], d[..., 0])


def intercept(pursuer: Tensor, evader: Tensor, evader_heading: Tensor, speed_ratio: float) -> tuple[Tensor, Tensor]:
    """Whether each pursuer can capture, and its intercept heading.

    With ``β = wrap(LOS(E→P) − θ_E)`` and ``s = (v_e/v_p) sin β``: feasible when ``|s| < 1`` and ``|β| < π/2``;
    the intercept heading is ``wrap(LOS(P→E) + asin(s))`` (``s`` clamped to ``[−1, 1]`` where infeasible, so the
    heading is finite everywhere).

    Args:
        pursuer: positions ``(*B, n, 2)``; evader: ``(*B, 2)``; evader_heading: ``(*B,)``.
        speed_ratio: ``v_e / v_p``.

    Shape:
        ``(*B, n)`` bool and ``(*B, n)`` headings.

    Example:
        >>> feasible, heading = intercept(torch.tensor([[10.0, 5.0]]), torch.zeros(2), torch.tensor(0.0), 1.4)
        >>> bool(feasible[0]), round(float(heading[0]), 3)  # atan2(-5, -10) + asin(1.4 sin atan2(5, 10))
        (True, -2.001)
    """
    e = evader.unsqueeze(-2)
    feasible, offset = intercept_offset(wrap_angle(line_of_sight(e, pursuer) - evader_heading.unsqueeze(-1)),
                                        speed_ratio)
    return feasible, wrap_angle(line_of_sight(pursuer, e) + offset)


def intercept_offset(beta: Tensor, speed_ratio: float) -> tuple[Tensor, Tensor]:
    """The feasibility and the intercept heading relative to ``LOS(P→E)`` for ``β = wrap(LOS(E→P) − θ_E)``:
    ``|s| < 1`` and ``|β| < π/2`` with ``s = (v_e/v_p) sin β``, and ``asin(s)`` (``s`` clamped to ``[−1, 1]``).
    The one place of the capture geometry: :func:`intercept` and the line-of-sight frame's pursuer use it."""
    s = speed_ratio * torch.sin(beta)
    return (s.abs() < 1.0) & (beta.abs() < math.pi / 2), torch.asin(s.clamp(-1.0, 1.0))


def pursuer_reward(feasible: Tensor, heading: Tensor, target: Tensor, relative_speed: Tensor) -> Tensor:
    """``2 exp(−Δθ²) − 1`` where the pursuer can capture (``Δθ = wrap(heading − target)``, its heading's error from
    the intercept heading), else ``−|relative speed|``; every argument ``(*B, n)``."""
    error = wrap_angle(heading - target)
    return torch.where(feasible, 2.0 * torch.exp(-error.square()) - 1.0, -relative_speed)


@dataclass(frozen=True)
class ClassicalPursuer:
    """The classical pursuer: the intercept heading where it can capture, else straight at the evader (its LOS).

    Works on a pursuer's observations in ``frame`` and returns its action in that frame: ``"absolute"``,
    observations ``(…, 3)`` ``(dx, dy, evader_heading)`` (``dx, dy`` the evader's position relative to the
    pursuer) and absolute headings ``(…)``; ``"line_of_sight"``, observations ``(…, 2)`` ``(distance, β)`` and
    headings relative to the line of sight ``LOS(P→E)``.  With ``shadow``, where it cannot capture it takes the
    evader's heading instead (the heading the reward asks for there: the smallest relative speed).
    """

    speed_ratio: float
    shadow: bool = False
    frame: str = "absolute"

    def __call__(self, obs: Tensor) -> Tensor:
        if self.frame == "line_of_sight":  # relative to LOS(P→E): the intercept asin(r sin β), the evader's π − β
            beta = obs[..., 1]
            feasible, offset = intercept_offset(beta, self.speed_ratio)
            otherwise = wrap_angle(math.pi - beta) if self.shadow else torch.zeros_like(beta)
            return torch.where(feasible, offset, otherwise)
        rel, heading = obs[..., :2], obs[..., 2]
        zero = torch.zeros_like(rel)
        feasible, target = intercept(zero.unsqueeze(-2), rel, heading, self.speed_ratio)
        otherwise = heading if self.shadow else line_of_sight(zero, rel)
        return torch.where(feasible[..., 0], target[..., 0], otherwise)


@dataclass(frozen=True)
class FleeingEvader:
    """The evader of the definition: keeps its heading, and flees along the line of sight from the nearest pursuer
    once that one is within ``flee_radius``; observations ``(…, 3)`` ``(dx, dy, heading)`` -> headings ``(…)``."""

    flee_radius: float

    def __call__(self, obs: Tensor) -> Tensor:
        rel = obs[..., :2]
        near = rel.square().sum(-1) < self.flee_radius ** 2
        return torch.where(near, torch.atan2(rel[..., 1], rel[..., 0]), obs[..., 2])


@dataclass(frozen=True)
class MultiPursuerGame:
    """``pursuers`` pursuers against one faster evader, for ``L`` learners each playing its own game.

    Args:
        pursuers: ``n`` (1 to 32).
        start: ``"ring"``: the evader at the origin with a uniform heading, the pursuers on a ring around it,
            pursuer ``i`` at the angle ``(i + 1/2) 2π/n`` (its own sector: a formation; moved by up to ``jitter`` ×
            half the spacing) and a uniform distance in ``ring``, drawn from each learner's key and episode (the
            game is invariant under rotation, so a uniform heading covers every orientation of the ring);
            ``"matlab"``: the definition's start for three pursuers (pursuers at (−5, 5), (10, 10), (0, −5), the
            evader's heading 0.4 rad), every episode.
        ring: ``(r_min, r_max)`` of the ring starts (m).
        jitter: in ``[0, 1]``.
        frame: what a pursuer sees and steers by: ``"absolute"`` (the definition: ``(dx, dy, evader_heading)``,
            the evader's position relative to the pursuer's and its heading, and the action an absolute heading) or
            ``"line_of_sight"`` (ours: ``(distance, β)``, the distance to the evader and the definition's
            ``β = LOS(E→P) − θ_E``, and the action a heading relative to ``LOS(P→E)``).  The rules, the reward
            and the ends are the same; only the pursuers' coordinates differ.  In the line-of-sight frame the
            intercept heading is a function of ``β`` alone; in the absolute frame it needs ``atan2(dy, dx)`` and
            the evader's heading together, which no grid of a few sets on the three inputs represents
            (the README, "Several pursuers and a faster evader").
        pursuer_speed, evader_speed: ``v_p``, ``v_e`` (m/s).
        capture_radius: a capture when a pursuer is within it, before or after a step (m).
        flee_radius: the evader flees once the nearest pursuer is within it (m).
        time_step: ``T`` (s); max_steps: the steps of a game.
        dtype: of the games' tensors.

    Example:
        >>> game = MultiPursuerGame(pursuers=4)
        >>> state = game.reset(rng.learner_keys(0, 2), torch.zeros(2, dtype=torch.int64))
        >>> state.pursuers.shape, game.roles
        (torch.Size([2, 4, 3]), ('pursuer_0', 'pursuer_1', 'pursuer_2', 'pursuer_3', 'evader'))
    """

    pursuers: int = 3
    start: str = "ring"
    ring: tuple[float, float] = (5.0, 10.0)
    jitter: float = 0.0
    frame: str = "absolute"
    pursuer_speed: float = 1.0
    evader_speed: float = 1.4
    capture_radius: float = 0.5
    flee_radius: float = 1.0
    time_step: float = 0.1
    max_steps: int = 200
    dtype: torch.dtype = torch.float64

    def __post_init__(self) -> None:
        check_range("game", "pursuers", self.pursuers, 1, 32)
        check_choice("game", "start", self.start, STARTS)
        if self.start == "matlab" and self.pursuers != len(MATLAB_PURSUERS):
            raise ValueError(f"game.start=matlab is the start of {len(MATLAB_PURSUERS)} pursuers; game.pursuers="
                             f"{self.pursuers} needs game.start=ring")
        ring = tuple(float(r) for r in self.ring)
        if len(ring) != 2 or not 0.0 < ring[0] <= ring[1]:
            raise ValueError(f"game.ring must be [r_min, r_max] with 0 < r_min <= r_max, got {list(self.ring)}")
        object.__setattr__(self, "ring", ring)
        check_range("game", "jitter", self.jitter, 0.0, 1.0)
        check_choice("game", "frame", self.frame, FRAMES)
        for name in ("pursuer_speed", "evader_speed", "capture_radius", "flee_radius", "time_step"):
            check_range("game", name, getattr(self, name), 0.0, None, low_open=True)
        check_range("game", "max_steps", self.max_steps, 1, None)

    @property
    def roles(self) -> tuple[str, ...]:
        return (*self.pursuer_roles, EVADER)

    @property
    def role_groups(self) -> tuple[tuple[str, ...], ...]:
        """The pursuers: roles with the same spaces, which one method's agent plays stacked (one ``act`` and one
        ``learn`` for all ``n``, :class:`~fuzzytorch.training.tick.Tick`), each still its own learner."""
        return (self.pursuer_roles,)

    @property
    def pursuer_roles(self) -> tuple[str, ...]:
        return tuple(f"pursuer_{i}" for i in range(self.pursuers))

    @property
    def speed_ratio(self) -> float:
        """``v_e / v_p``."""
        return self.evader_speed / self.pursuer_speed

    def encircles(self) -> bool:
        """The encirclement condition ``n · asin(v_p/v_e) ≥ π`` (with a faster evader): evenly spread pursuers'
        Apollonius circles leave the evader no gap."""
        return self.speed_ratio <= 1.0 or self.pursuers * math.asin(1.0 / self.speed_ratio) >= math.pi

    # ------------------------------------------------------------------ spaces
    def observation_space(self, role: str) -> Box:
        """A pursuer: ``(dx, dy, evader_heading)`` (``frame="absolute"``) or ``(distance, beta)``
        (``"line_of_sight"``); the evader: ``(dx, dy, heading)`` from the nearest pursuer.  Positions are
        unbounded, typical over ``±r_max`` (``[−10, 10]`` by default; a distance over ``[0, r_max]``); angles in
        ``[−π, π]``."""
        self._check_role(role)
        r = self.ring[1]
        if role != EVADER and self.frame == "line_of_sight":
            return Box(PURSUER_NAMES[self.frame], (0.0, -math.pi), (math.inf, math.pi),
                       typical=((0.0, r), (-math.pi, math.pi)))
        names = EVADER_NAMES if role == EVADER else PURSUER_NAMES[self.frame]
        return Box(names, (-math.inf, -math.inf, -math.pi), (math.inf, math.inf, math.pi),
                   typical=((-r, r), (-r, r), (-math.pi, math.pi)))

    def action_space(self, role: str) -> Box:
        """The heading ``u`` (rad) in ``[−π, π]``, a pursuer's relative to ``LOS(P→E)`` in the line-of-sight frame;
        any other value is wrapped into it."""
        self._check_role(role)
        return Box(("heading",), (-math.pi,), (math.pi,))

    def strategies(self) -> dict[str, ClassicalPursuer | FleeingEvader]:
        """The classical policy of every role: :class:`ClassicalPursuer` and :class:`FleeingEvader`."""
        pursuer = ClassicalPursuer(self.speed_ratio, frame=self.frame)
        return {**dict.fromkeys(self.pursuer_roles, pursuer), EVADER: FleeingEvader(self.flee_radius)}

    # ------------------------------------------------------------------ the pure functions
    def reset(self, keys: Tensor, episode: Tensor) -> MultiPursuerState:
        n, device = self.pursuers, keys.device
        if self.start == "matlab":
            p = torch.tensor(MATLAB_PURSUERS, dtype=self.dtype, device=device).expand(*keys.shape, n, 2)
            heading = torch.full(keys.shape, MATLAB_EVADER_HEADING, dtype=self.dtype, device=device)
        else:  # 1 + 2n draws an episode: the evader's heading, n distances, n jitters
            draws = 1 + 2 * n
            counter = episode.to(torch.int64).unsqueeze(-1) * draws + torch.arange(draws, device=device)
            u = rng.uniform(keys.unsqueeze(-1), rng.GAME_START, counter, self.dtype)
            heading = math.pi * (2.0 * u[..., 0] - 1.0)
            spacing = 2.0 * math.pi / n
            slots = (torch.arange(n, dtype=self.dtype, device=device) + 0.5) * spacing  # pursuer i's own sector
            angle = slots + self.jitter * spacing / 2 * (2.0 * u[..., 1 + n:] - 1.0)
            radius = self.ring[0] + (self.ring[1] - self.ring[0]) * u[..., 1:1 + n]
            p = torch.stack([radius * torch.cos(angle), radius * torch.sin(angle)], -1)
        pursuers = torch.cat([p, torch.zeros_like(p[..., :1])], -1).contiguous()
        zero = torch.zeros_like(heading)
        evader = torch.stack([zero, zero, heading], -1)
        return MultiPursuerState(pursuers, evader, torch.zeros(keys.shape, dtype=torch.int64, device=device))

    def observe(self, state: MultiPursuerState) -> dict[str, Tensor]:
        obs = self.observe_pursuers(state)
        return {**dict(zip(self.pursuer_roles, obs.unbind(-2), strict=True)), EVADER: self.observe_evader(state)}

    def observe_pursuers(self, state: MultiPursuerState) -> Tensor:
        """Every pursuer's observation ``(L, n, 3)`` (``(L, n, 2)`` in the line-of-sight frame)."""
        rel = state.evader[..., :2].unsqueeze(-2) - state.pursuers[..., :2]
        heading = state.evader[..., 2:].unsqueeze(-2).expand_as(rel[..., :1])
        if self.frame == "line_of_sight":  # β = LOS(E→P) − θ_E = LOS(P→E) + π − θ_E
            beta = wrap_angle(torch.atan2(rel[..., 1], rel[..., 0]) + math.pi - heading[..., 0])
            return torch.stack([rel.square().sum(-1).sqrt(), beta], -1)
        return torch.cat([rel, heading], -1)

    def observe_evader(self, state: MultiPursuerState) -> Tensor:
        """The evader's observation ``(L, 3)``: its position relative to the nearest pursuer, its heading."""
        rel = state.evader[..., :2].unsqueeze(-2) - state.pursuers[..., :2]
        nearest = rel.square().sum(-1).argmin(-1, keepdim=True)
        near = rel.gather(-2, nearest.unsqueeze(-1).expand(*nearest.shape, 2)).squeeze(-2)
        return torch.cat([near, state.evader[..., 2:]], -1)

    def step(self, state: MultiPursuerState, actions: dict[str, Tensor]) -> StepResult:
        T, vp, ve = self.time_step, self.pursuer_speed, self.evader_speed
        a_p = wrap_angle(torch.stack([actions[role] for role in self.pursuer_roles], -1).to(self.dtype))
        u_e = wrap_angle(actions[EVADER].to(self.dtype))
        p, e = state.pursuers[..., :2], state.evader[..., :2]
        # the pursuers' headings: their actions, or their actions relative to LOS(P→E) in the line-of-sight frame
        u_p = wrap_angle(line_of_sight(p, e.unsqueeze(-2)) + a_p) if self.frame == "line_of_sight" else a_p
        feasible, target = intercept(p, e, state.evader[..., 2], self.speed_ratio)
        vel_p = vp * torch.stack([torch.cos(u_p), torch.sin(u_p)], -1)
        vel_e = ve * torch.stack([torch.cos(u_e), torch.sin(u_e)], -1)
        relative_speed = (vel_e.unsqueeze(-2) - vel_p).square().sum(-1).sqrt()
        reward = pursuer_reward(feasible, u_p, target, relative_speed)
        p_next, e_next = p + T * vel_p, e + T * vel_e
        nxt = MultiPursuerState(torch.cat([p_next, u_p.unsqueeze(-1)], -1), torch.cat([e_next, u_e.unsqueeze(-1)], -1),
                                state.steps + 1)
        close = self.capture_radius ** 2
        captured = (((p - e.unsqueeze(-2)).square().sum(-1) < close) |
                    ((p_next - e_next.unsqueeze(-2)).square().sum(-1) < close)).any(-1)
        can_capture = intercept(p_next, e_next, u_e, self.speed_ratio)[0].any(-1)
        truncated = ~captured & (~can_capture | (nxt.steps >= self.max_steps))
        rewards = dict(zip(self.pursuer_roles, reward.unbind(-1), strict=True))
        rewards[EVADER] = -reward.mean(-1)
        applied = {**dict(zip(self.pursuer_roles, a_p.unbind(-1), strict=True)), EVADER: u_e}
        return StepResult(nxt, rewards, captured, truncated, applied)

    def escaped(self, state: MultiPursuerState) -> Tensor:
        """Whether no pursuer can capture the evader of ``state`` ``(L,)`` (the games that end by escape)."""
        return ~intercept(state.pursuers[..., :2], state.evader[..., :2], state.evader[..., 2],
                          self.speed_ratio)[0].any(-1)

    def _check_role(self, role: str) -> None:
        if role not in self.roles:
            raise ValueError(f"role must be one of {list(self.roles)}, got {role!r}")


class Plays(NamedTuple):
    """What :func:`play` returns: ``capture_time`` ``(L, S)`` in seconds (NaN: no capture), ``escaped`` ``(L, S)``
    (ended because no pursuer could capture) and, with ``paths``, the positions ``(L, S, steps + 1, n + 1, 2)``
    (the pursuers, then the evader; held after the end)."""

    capture_time: Tensor
    escaped: Tensor
    paths: Tensor | None


@torch.no_grad()
def play(game: MultiPursuerGame, players: dict, keys: Tensor, learners: int, paths: bool = False) -> Plays:
    """Plays the starts of ``keys`` ``(S,)`` (``game.reset(keys, 0)``) for ``learners`` learners at once, the
    ``L × S`` games in one batch, until every game has ended.

    Args:
        game: the game.
        players: ``{role: policy}`` for every role, a policy mapping observations ``(L, S, 3)`` to headings
            ``(L, S)`` (a learner's greedy policy, or a strategy of :meth:`MultiPursuerGame.strategies`).
        keys: one key per start (:func:`fuzzytorch.rng.learner_keys`).
        learners: ``L``.
        paths: also return every position.

    Example:
        >>> game = MultiPursuerGame(pursuers=3, start="matlab")
        >>> play(game, game.strategies(), rng.learner_keys(0, 1), learners=1).capture_time
        tensor([[9.1000]], dtype=torch.float64)
    """
    L, S = learners, keys.shape[0]
    state = game.reset(keys.repeat(L), torch.zeros(L * S, dtype=torch.int64, device=keys.device))
    trail: list[Tensor] = []
    played = play_games(game, state, players, (L, S), game.max_steps, trail.append if paths else None)
    path = (torch.stack([_positions(s) for s in trail], -3).reshape(L, S, len(trail), game.pursuers + 1, 2)
            if paths else None)
    return plays(game, played, L, S, path)


def plays(game: MultiPursuerGame, played: Played, learners: int, starts: int, path: Tensor | None = None) -> Plays:
    """:class:`Plays` of ``learners × starts`` games played to their ends (:class:`Played`, of batch ``(L · S)`` or
    ``(L, S)``)."""
    L, S = learners, starts
    escaped = played.truncated & game.escaped(played.state)
    time = torch.where(played.terminated, played.state.steps.to(game.dtype) * game.time_step, torch.nan)
    return Plays(time.reshape(L, S), escaped.reshape(L, S), path)


def _positions(state: MultiPursuerState) -> Tensor:
    return torch.cat([state.pursuers[..., :2], state.evader[..., :2].unsqueeze(-2)], -2)
