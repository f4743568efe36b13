"""Gymnasium's classic control, batched in torch: Pendulum-v1, MountainCarContinuous-v0 and CartPole-v1.

Each game implements :mod:`fuzzytorch.games.protocol` with one role, ``"agent"``, and reproduces Gymnasium's
environment (``gymnasium/envs/classic_control/``, with the ``TimeLimit`` of ``gymnasium.make``) step for step: the
same dynamics in the same order of floating-point operations, the same clipping, rewards, terminations and time
limits, and the same start distribution (drawn from each learner's key and episode counter by
:func:`fuzzytorch.rng.uniform` on stream :data:`fuzzytorch.rng.GAME_START`: the same distribution as Gymnasium's
``reset``, not the same numbers).  :meth:`initial_state` starts from a given physical state instead, e.g. the
``env.unwrapped.state`` of a Gymnasium env after ``reset(seed=…)``, and :meth:`physical` gives it back.

Like :class:`fuzzytorch.games.core.PursuitEvasion` every game is a frozen object of validated Python numbers whose
methods are pure functions of a ``NamedTuple`` state of tensors (learners first, any batch shape), with no branch
on a tensor value, so ``torch.compile(fullgraph=True)`` traces a step.  The state's dtype is the game's ``dtype``
(float64, as Gymnasium computes, by default; float32 works); its device is that of the keys.

Two conventions differ from Gymnasium's, by the protocol's definition:

- ``terminated`` and ``truncated`` are never both True: a termination on the last step of the time limit is a
  termination (Gymnasium's ``TimeLimit`` reports both).
- Stepping a game that has terminated is the caller's business (the trainer resets it): the game goes on with
  its dynamics and rewards, where Gymnasium calls it undefined behaviour (CartPole warns and pays 0).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, NamedTuple

import torch
from torch import Tensor

from fuzzytorch import rng
from fuzzytorch._checks import check_positive
from fuzzytorch.games.protocol import Box, Discrete, StepResult

ROLE = "agent"
DTYPES = {"float64": torch.float64, "float32": torch.float32}


def angle_normalize(angle: Tensor) -> Tensor:
    """``((angle + pi) % (2 pi)) - pi``: Gymnasium's Pendulum wraps the angle of its cost into ``[-pi, pi)``.

    Example:
        >>> angle_normalize(torch.tensor(3 * math.pi / 2, dtype=torch.float64))
        tensor(-1.5708, dtype=torch.float64)
    """
    return torch.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


def _check_steps(value: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise ValueError(f"max_steps must be an integer >= 1, got {value!r}")
    return int(value)


def _check_dtype(value: torch.dtype | str) -> torch.dtype:
    dtype = DTYPES.get(value, value) if isinstance(value, str) else value
    if dtype not in DTYPES.values():
        raise ValueError(f"dtype must be one of {list(DTYPES)} (or the torch dtype), got {value!r}")
    return dtype


class _ClassicControl:
    """What the three games share: one role, the dtype, the time limit and the draws of a start."""

    roles: ClassVar[tuple[str, ...]] = (ROLE,)
    gymnasium_id: ClassVar[str]
    state_names: ClassVar[tuple[str, ...]]  # the fields of :meth:`physical`, in Gymnasium's ``env.state`` order
    dtype: torch.dtype
    max_steps: int

    def _validate(self, **positive: float) -> None:
        checked = {name: check_positive(name, value) for name, value in positive.items()}
        checked["max_steps"] = _check_steps(self.max_steps)
        checked["dtype"] = _check_dtype(self.dtype)
        for name, value in checked.items():  # plain Python numbers, so that a Hydra `2` behaves as a float
            object.__setattr__(self, name, value)

    def _check_role(self, role: str) -> None:
        if role not in self.roles:
            raise ValueError(f"role must be one of {list(self.roles)}, got {role!r}")

    def _uniforms(self, keys: Tensor, episode: Tensor, low: tuple[float, ...], high: tuple[float, ...]
                  ) -> list[Tensor]:
        """One uniform draw in ``[low[i], high[i])`` per coordinate ``i``, as ``np_random.uniform(low, high)``
        computes it (``low + (high - low) * u``); counter ``episode * n + i`` of stream ``GAME_START``, all ``n``
        drawn by one call."""
        n = len(low)
        counter = episode.to(torch.int64).unsqueeze(-1) * n + torch.arange(n, device=episode.device)
        u = rng.uniform(keys.unsqueeze(-1), rng.GAME_START, counter, self.dtype).unbind(-1)
        return [lo + (hi - lo) * u_i for lo, hi, u_i in zip(low, high, u, strict=True)]

    def _steps(self, like: Tensor, steps: Tensor | int) -> Tensor:
        return torch.as_tensor(steps, dtype=torch.int64, device=like.device).expand(like.shape).clone()

    def _physical_fields(self, physical: Tensor) -> list[Tensor]:
        physical = torch.as_tensor(physical, dtype=self.dtype)
        if physical.dim() == 0 or physical.shape[-1] != len(self.state_names):
            raise ValueError(f"physical must have shape (*B, {len(self.state_names)}) {self.state_names}, "
                             f"got {tuple(physical.shape)}")
        # Own storage with standard strides: compiled code is specialised on strides (see core.initial_state).
        return [physical[..., i].clone(memory_format=torch.contiguous_format) for i in range(physical.shape[-1])]

    def physical(self, state: NamedTuple) -> Tensor:
        """The physical state ``(*B, n)`` in the order of Gymnasium's ``env.unwrapped.state`` (without ``steps``)."""
        return torch.stack(tuple(state[:len(self.state_names)]), dim=-1)

    def _ends(self, state: NamedTuple, terminated: Tensor) -> tuple[Tensor, Tensor]:
        steps = state.steps + 1
        return steps, (steps >= self.max_steps) & ~terminated


class PendulumState(NamedTuple):
    """The state of a batch of pendulums; every field has the batch shape ``(*B)``."""

    theta: Tensor  # rad, 0 upright, not wrapped
    theta_dot: Tensor  # rad/s
    steps: Tensor  # int64: steps since the reset


@dataclasses.dataclass(frozen=True)
class Pendulum(_ClassicControl):
    r"""Gymnasium's ``Pendulum-v1``: swing a pendulum up and hold it upright with a bounded torque.

    ## Action
    | index | name     | min          | max         |
    |-------|----------|--------------|-------------|
    | 0     | `torque` | -max_torque  | max_torque  |

    A tensor ``(*B)``, clipped to ``[-2, 2]`` N·m (the applied action).

    ## Observation
    | index | name        | min        | max       |
    |-------|-------------|------------|-----------|
    | 0     | `cos_theta` | -1         | 1         |
    | 1     | `sin_theta` | -1         | 1         |
    | 2     | `theta_dot` | -max_speed | max_speed |

    ## Dynamics and reward
    With the clipped torque ``u``: ``θ̇' = clip(θ̇ + (3g/(2l) sin θ + 3/(m l²) u) dt, ±max_speed)``,
    ``θ' = θ + θ̇' dt``; the reward is ``-(normalize(θ)² + 0.1 θ̇² + 0.001 u²)`` of the state *before* the step,
    ``normalize`` wrapping to ``[-pi, pi)`` (:func:`angle_normalize`).

    ## Starting state
    ``θ ~ U[-pi, pi)``, ``θ̇ ~ U[-1, 1)``.

    ## Episode end
    Never terminated; truncated after ``max_steps`` (200) steps.

    Args:
        max_speed: ``|θ̇|``'s bound (rad/s), 8.
        max_torque: the torque's bound (N·m), 2.
        dt: the time step (s), 0.05.
        g: gravity (m/s²), 10 (Gymnasium's ``g`` argument).
        m: the mass (kg), 1.
        l: the length (m), 1.
        max_steps: the time limit, 200.
        dtype: the state's dtype, ``torch.float64`` (or ``"float64"``) or float32.

    Examples:
        >>> game = Pendulum()
        >>> state = game.reset(rng.learner_keys(0, 3), torch.zeros(3, dtype=torch.int64))
        >>> game.observe(state)["agent"].shape
        torch.Size([3, 3])
        >>> result = game.step(state, {"agent": torch.full((3,), 5.0, dtype=torch.float64)})
        >>> result.applied["agent"]
        tensor([2., 2., 2.], dtype=torch.float64)
    """

    gymnasium_id: ClassVar[str] = "Pendulum-v1"
    state_names: ClassVar[tuple[str, ...]] = ("theta", "theta_dot")

    max_speed: float = 8.0
    max_torque: float = 2.0
    dt: float = 0.05
    g: float = 10.0
    m: float = 1.0
    l: float = 1.0  # noqa: E741 (Gymnasium's name)
    max_steps: int = 200
    dtype: torch.dtype = torch.float64

    def __post_init__(self) -> None:
        self._validate(max_speed=self.max_speed, max_torque=self.max_torque, dt=self.dt, g=self.g, m=self.m,
                       l=self.l)

    def observation_space(self, role: str = ROLE) -> Box:
        self._check_role(role)
        return Box(("cos_theta", "sin_theta", "theta_dot"), (-1.0, -1.0, -self.max_speed),  # an agent may see theta
                   (1.0, 1.0, self.max_speed), angles=(("theta", "sin_theta", "cos_theta"),))

    def action_space(self, role: str = ROLE) -> Box:
        self._check_role(role)
        return Box(("torque",), (-self.max_torque,), (self.max_torque,))

    def mirrored(self, role: str = ROLE) -> tuple[bool, ...]:
        """Which observations the mirror symmetry ``θ → −θ`` flips: ``sin θ`` and ``θ̇`` (``cos θ`` stays); the
        torque flips too (``method.symmetry=actor`` makes the actor odd under it)."""
        self._check_role(role)
        return (False, True, True)

    def initial_state(self, physical: Tensor, steps: Tensor | int = 0) -> PendulumState:
        """Games at the physical state ``(*B, 2)`` ``[θ, θ̇]`` (Gymnasium's ``env.unwrapped.state``), ``steps``
        steps into their episode."""
        theta, theta_dot = self._physical_fields(physical)
        return PendulumState(theta, theta_dot, self._steps(theta, steps))

    def reset(self, keys: Tensor, episode: Tensor) -> PendulumState:
        theta, theta_dot = self._uniforms(keys, episode, (-math.pi, -1.0), (math.pi, 1.0))
        return PendulumState(theta, theta_dot, self._steps(theta, 0))

    def observe(self, state: PendulumState) -> dict[str, Tensor]:
        return {ROLE: torch.stack((torch.cos(state.theta), torch.sin(state.theta), state.theta_dot), dim=-1)}

    def step(self, state: PendulumState, actions: dict[str, Tensor]) -> StepResult:
        th, thdot = state.theta, state.theta_dot
        u = torch.clamp(actions[ROLE].to(th.dtype), -self.max_torque, self.max_torque)
        costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
        newthdot = thdot + (3 * self.g / (2 * self.l) * torch.sin(th) + 3.0 / (self.m * self.l**2) * u) * self.dt
        newthdot = torch.clamp(newthdot, -self.max_speed, self.max_speed)
        newth = th + newthdot * self.dt
        terminated = torch.zeros_like(state.steps, dtype=torch.bool)
        steps, truncated = self._ends(state, terminated)
        return StepResult(PendulumState(newth, newthdot, steps), {ROLE: -costs}, terminated, truncated, {ROLE: u})


class MountainCarState(NamedTuple):
    """The state of a batch of mountain cars; every field has the batch shape ``(*B)``."""

    position: Tensor
    velocity: Tensor
    steps: Tensor  # int64: steps since the reset


@dataclasses.dataclass(frozen=True)
class MountainCarContinuous(_ClassicControl):
    r"""Gymnasium's ``MountainCarContinuous-v0``: drive an underpowered car up the right hill.

    ## Action
    | index | name    | min | max |
    |-------|---------|-----|-----|
    | 0     | `force` | -1  | 1   |

    A tensor ``(*B)``, clipped to ``[-1, 1]`` (the applied action).

    ## Observation
    | index | name       | min          | max          |
    |-------|------------|--------------|--------------|
    | 0     | `position` | min_position | max_position |
    | 1     | `velocity` | -max_speed   | max_speed    |

    ## Dynamics and reward
    With the clipped force ``f``: ``v' = clip(v + f·power - 0.0025 cos(3x), ±max_speed)``,
    ``x' = clip(x + v', [min_position, max_position])``, and ``v' = 0`` where ``x'`` is at ``min_position`` and
    ``v' < 0``.  The reward is ``100`` on reaching the goal minus ``0.1 a²`` of the action *as given* (before
    clipping, as Gymnasium computes it).

    Gymnasium keeps this state as float32 between steps, and the precision of its step's arithmetic follows
    NumPy's promotion of the action's dtype (float32 throughout for a float32 action, float64 for an unclipped
    float64 one, float32 again for a clipped one).  The game computes in its own dtype, in Gymnasium's order of
    operations: one step from the same state agrees with Gymnasium's to float32 rounding, and over an episode
    the two drift apart by up to ~1e-5 of the track (measured over 20,000 steps of random actions, with the same
    terminations).

    ## Starting state
    ``x ~ U[-0.6, -0.4)``, ``v = 0``.

    ## Episode end
    Terminated when ``x' >= goal_position`` (0.45) and ``v' >= goal_velocity`` (0); truncated after ``max_steps``
    (999) steps.

    Args:
        min_position, max_position: the track (-1.2, 0.6).
        max_speed: ``|v|``'s bound, 0.07.
        goal_position, goal_velocity: the goal (0.45, 0; Gymnasium's ``goal_velocity`` argument).
        power: the force's gain, 0.0015.
        max_steps: the time limit, 999.
        dtype: the state's dtype, ``torch.float64`` (or ``"float64"``) or float32.

    Examples:
        >>> game = MountainCarContinuous()
        >>> state = game.initial_state(torch.tensor([[0.449, 0.06]], dtype=torch.float64))
        >>> result = game.step(state, {"agent": torch.tensor([1.0], dtype=torch.float64)})
        >>> result.terminated, result.reward["agent"]
        (tensor([True]), tensor([99.9000], dtype=torch.float64))
    """

    gymnasium_id: ClassVar[str] = "MountainCarContinuous-v0"
    state_names: ClassVar[tuple[str, ...]] = ("position", "velocity")

    min_position: float = -1.2
    max_position: float = 0.6
    max_speed: float = 0.07
    goal_position: float = 0.45
    goal_velocity: float = 0.0
    power: float = 0.0015
    max_steps: int = 999
    dtype: torch.dtype = torch.float64

    min_action: ClassVar[float] = -1.0
    max_action: ClassVar[float] = 1.0

    def __post_init__(self) -> None:
        self._validate(max_speed=self.max_speed, power=self.power)
        for name in ("min_position", "max_position", "goal_position", "goal_velocity"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
            object.__setattr__(self, name, value)
        if not self.min_position < self.goal_position <= self.max_position:
            raise ValueError(f"goal_position must be in (min_position, max_position] = ({self.min_position}, "
                             f"{self.max_position}], got {self.goal_position}")

    def observation_space(self, role: str = ROLE) -> Box:
        self._check_role(role)
        return Box(("position", "velocity"), (self.min_position, -self.max_speed), (self.max_position, self.max_speed))

    def action_space(self, role: str = ROLE) -> Box:
        self._check_role(role)
        return Box(("force",), (self.min_action,), (self.max_action,))

    def initial_state(self, physical: Tensor, steps: Tensor | int = 0) -> MountainCarState:
        """Games at the physical state ``(*B, 2)`` ``[x, v]`` (Gymnasium's ``env.unwrapped.state``), ``steps``
        steps into their episode."""
        position, velocity = self._physical_fields(physical)
        return MountainCarState(position, velocity, self._steps(position, steps))

    def reset(self, keys: Tensor, episode: Tensor) -> MountainCarState:
        (position,) = self._uniforms(keys, episode, (-0.6,), (-0.4,))
        return MountainCarState(position, torch.zeros_like(position), self._steps(position, 0))

    def observe(self, state: MountainCarState) -> dict[str, Tensor]:
        return {ROLE: torch.stack((state.position, state.velocity), dim=-1)}

    def step(self, state: MountainCarState, actions: dict[str, Tensor]) -> StepResult:
        position, velocity = state.position, state.velocity
        action = actions[ROLE].to(position.dtype)
        force = torch.clamp(action, self.min_action, self.max_action)
        velocity = velocity + (force * self.power - 0.0025 * torch.cos(3 * position))
        velocity = torch.clamp(velocity, -self.max_speed, self.max_speed)
        position = torch.clamp(position + velocity, self.min_position, self.max_position)
        velocity = torch.where((position == self.min_position) & (velocity < 0), torch.zeros_like(velocity), velocity)
        terminated = (position >= self.goal_position) & (velocity >= self.goal_velocity)
        reward = torch.where(terminated, 100.0, 0.0).to(action.dtype) - action * action * 0.1
        steps, truncated = self._ends(state, terminated)
        return StepResult(MountainCarState(position, velocity, steps), {ROLE: reward}, terminated, truncated,
                          {ROLE: force})


class CartPoleState(NamedTuple):
    """The state of a batch of cart-poles; every field has the batch shape ``(*B)``."""

    x: Tensor  # m
    x_dot: Tensor  # m/s
    theta: Tensor  # rad, 0 upright
    theta_dot: Tensor  # rad/s
    steps: Tensor  # int64: steps since the reset


KINEMATICS_INTEGRATORS = ("euler", "semi-implicit euler")


@dataclasses.dataclass(frozen=True)
class CartPole(_ClassicControl):
    r"""Gymnasium's ``CartPole-v1``: balance a pole on a cart by pushing the cart left or right.

    ## Action
    ``Discrete(2)``, an int64 tensor ``(*B)``: ``1`` pushes the cart right with ``force_mag`` (10 N), any other
    value left.

    ## Observation
    | index | name        | min     | max    | typical (for fuzzy sets)     |
    |-------|-------------|---------|--------|------------------------------|
    | 0     | `x`         | -4.8    | 4.8    | ±2.4 (the termination bound) |
    | 1     | `x_dot`     | -inf    | inf    | ±3                           |
    | 2     | `theta`     | -0.4189 | 0.4189 | ±0.2094 (12°, the bound)     |
    | 3     | `theta_dot` | -inf    | inf    | ±3.5                         |

    (Gymnasium returns the float64 state cast to float32; this game returns the state in its dtype.)

    ## Dynamics and reward
    Barto, Sutton & Anderson's equations with Gymnasium's ``kinematics_integrator`` (``"euler"``, the default: the
    positions move with the old velocities; ``"semi-implicit euler"``: with the new ones), ``tau`` = 0.02 s.
    Reward 1 every step, the terminating one included (``sutton_barto_reward``: 0, and -1 on termination).

    ## Starting state
    Each of the four coordinates ``~ U[-0.05, 0.05)``.

    ## Episode end
    Terminated when ``|x| > 2.4`` or ``|θ| > 12°`` after the step; truncated after ``max_steps`` (500) steps.

    Args:
        gravity, masscart, masspole, length (half the pole's), force_mag, tau: Gymnasium's constants.
        theta_threshold_radians, x_threshold: the termination bounds (12·2π/360 rad, 2.4 m).
        kinematics_integrator: ``"euler"`` or ``"semi-implicit euler"``.
        sutton_barto_reward: Gymnasium's argument of that name.
        max_steps: the time limit, 500.
        dtype: the state's dtype, ``torch.float64`` (or ``"float64"``) or float32.

    Examples:
        >>> game = CartPole()
        >>> state = game.reset(rng.learner_keys(0, 4), torch.zeros(4, dtype=torch.int64))
        >>> result = game.step(state, {"agent": torch.tensor([0, 1, 1, 0])})
        >>> result.reward["agent"]
        tensor([1., 1., 1., 1.], dtype=torch.float64)
    """

    gymnasium_id: ClassVar[str] = "CartPole-v1"
    state_names: ClassVar[tuple[str, ...]] = ("x", "x_dot", "theta", "theta_dot")

    gravity: float = 9.8
    masscart: float = 1.0
    masspole: float = 0.1
    length: float = 0.5
    force_mag: float = 10.0
    tau: float = 0.02
    theta_threshold_radians: float = 12 * 2 * math.pi / 360
    x_threshold: float = 2.4
    kinematics_integrator: str = "euler"
    sutton_barto_reward: bool = False
    max_steps: int = 500
    dtype: torch.dtype = torch.float64

    def __post_init__(self) -> None:
        self._validate(gravity=self.gravity, masscart=self.masscart, masspole=self.masspole, length=self.length,
                       force_mag=self.force_mag, tau=self.tau, theta_threshold_radians=self.theta_threshold_radians,
                       x_threshold=self.x_threshold)
        if self.kinematics_integrator not in KINEMATICS_INTEGRATORS:
            raise ValueError(f"kinematics_integrator must be one of {list(KINEMATICS_INTEGRATORS)}, "
                             f"got {self.kinematics_integrator!r}")
        if not isinstance(self.sutton_barto_reward, bool):
            raise ValueError(f"sutton_barto_reward must be a bool, got {self.sutton_barto_reward!r}")

    @property
    def total_mass(self) -> float:
        return self.masspole + self.masscart

    @property
    def polemass_length(self) -> float:
        return self.masspole * self.length

    plot_inputs = ("theta", "theta_dot")  # the report's policy plot (fuzzytorch.report.returns), the rest at 0

    def observation_space(self, role: str = ROLE) -> Box:
        self._check_role(role)
        x, theta = self.x_threshold, self.theta_threshold_radians
        return Box(("x", "x_dot", "theta", "theta_dot"), (-2 * x, -math.inf, -2 * theta, -math.inf),
                   (2 * x, math.inf, 2 * theta, math.inf), typical=((-x, x), (-3.0, 3.0), (-theta, theta), (-3.5, 3.5)))

    def action_space(self, role: str = ROLE) -> Discrete:
        self._check_role(role)
        return Discrete(2, ("left", "right"))

    def mirrored(self, role: str = ROLE) -> tuple[bool, ...]:
        """The mirror ``x → −x`` flips every observation, and the push (left ↔ right: ``fql``'s symmetry=q)."""
        return self._check_role(role) or (True, True, True, True)

    def initial_state(self, physical: Tensor, steps: Tensor | int = 0) -> CartPoleState:
        """Games at the physical state ``(*B, 4)`` ``[x, ẋ, θ, θ̇]`` (Gymnasium's ``env.unwrapped.state``),
        ``steps`` steps into their episode."""
        x, x_dot, theta, theta_dot = self._physical_fields(physical)
        return CartPoleState(x, x_dot, theta, theta_dot, self._steps(x, steps))

    def reset(self, keys: Tensor, episode: Tensor) -> CartPoleState:
        x, x_dot, theta, theta_dot = self._uniforms(keys, episode, (-0.05,) * 4, (0.05,) * 4)
        return CartPoleState(x, x_dot, theta, theta_dot, self._steps(x, 0))

    def observe(self, state: CartPoleState) -> dict[str, Tensor]:
        return {ROLE: torch.stack((state.x, state.x_dot, state.theta, state.theta_dot), dim=-1)}

    def step(self, state: CartPoleState, actions: dict[str, Tensor]) -> StepResult:
        x, x_dot, theta, theta_dot = state.x, state.x_dot, state.theta, state.theta_dot
        action = actions[ROLE]
        force = torch.where(action == 1, self.force_mag, -self.force_mag).to(x.dtype)
        costheta = torch.cos(theta)
        sintheta = torch.sin(theta)
        temp = (force + self.polemass_length * theta_dot**2 * sintheta) / self.total_mass
        thetaacc = (self.gravity * sintheta - costheta * temp) / (
            self.length * (4.0 / 3.0 - self.masspole * costheta**2 / self.total_mass)
        )
        xacc = temp - self.polemass_length * thetaacc * costheta / self.total_mass
        if self.kinematics_integrator == "euler":
            x = x + self.tau * x_dot
            x_dot = x_dot + self.tau * xacc
            theta = theta + self.tau * theta_dot
            theta_dot = theta_dot + self.tau * thetaacc
        else:
            x_dot = x_dot + self.tau * xacc
            x = x + self.tau * x_dot
            theta_dot = theta_dot + self.tau * thetaacc
            theta = theta + self.tau * theta_dot
        terminated = ((x < -self.x_threshold) | (x > self.x_threshold)
                      | (theta < -self.theta_threshold_radians) | (theta > self.theta_threshold_radians))
        reward = -terminated.to(x.dtype) if self.sutton_barto_reward else torch.ones_like(x)
        steps, truncated = self._ends(state, terminated)
        return StepResult(CartPoleState(x, x_dot, theta, theta_dot, steps), {ROLE: reward}, terminated, truncated,
                          {ROLE: action})


GAMES = {"pendulum": Pendulum, "mountain_car_continuous": MountainCarContinuous, "cartpole": CartPole}
