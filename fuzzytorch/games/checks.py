"""``check_game``: the test that says an object is a game of :mod:`fuzzytorch.games.protocol`.

Like scikit-learn's ``check_estimator``, one function runs every property the tick, the engine and the adapters
rely on, and raises an ``AssertionError`` that names the first one a game breaks::

    from fuzzytorch.games.checks import check_game
    check_game(CartPole())
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from fuzzytorch import rng
from fuzzytorch.games.protocol import Box, Discrete, Game, StepResult, select

# The checker's own streams of random actions (not a game's or an agent's: they only drive the checks).
_ACTION_STREAM = 900


def _fail(message: str) -> None:
    raise AssertionError(message)


def _fields(state: Any, learners: int, what: str) -> list[Tensor]:
    if not (isinstance(state, tuple) and hasattr(state, "_fields")):
        _fail(f"{what} must be a NamedTuple of tensors, got {type(state).__name__}")
    for name, value in zip(state._fields, state, strict=True):
        if not isinstance(value, Tensor) or value.dim() == 0 or value.shape[0] != learners:
            shape = tuple(value.shape) if isinstance(value, Tensor) else type(value).__name__
            _fail(f"{what}.{name} must be a tensor with the learners ({learners}) first, got {shape}")
    return list(state)


def _learner(state: Any, k: int) -> Any:
    return type(state)(*(field[k:k + 1] for field in state))


def _same(a: Any, b: Any, what: str) -> None:
    """Equal field by field: integers and bools exactly; floats to a few ulps, since a batch and a single learner
    may run the vectorised and the scalar kernel of a transcendental function, which can round differently."""
    for name, x, y in zip(getattr(a, "_fields", range(len(a))), a, b, strict=True):
        if x.dtype != y.dtype or x.shape != y.shape:
            _fail(f"{what}: field {name} is {x.dtype} {tuple(x.shape)} against {y.dtype} {tuple(y.shape)}")
        if x.is_floating_point():
            eps = torch.finfo(x.dtype).eps
            if not torch.allclose(x, y, rtol=8 * eps, atol=8 * eps, equal_nan=True):
                _fail(f"{what}: field {name} differs by up to {(x - y).abs().max().item():.3g}")
        elif not torch.equal(x, y):
            _fail(f"{what}: field {name} differs")


def random_actions(game: Game, keys: Tensor, counter: Tensor, dtype: torch.dtype) -> dict[str, Tensor]:
    """One uniformly random action per role and learner, a pure function of (key, counter): uniform in a Box's
    finite ranges (:meth:`Box.ranges`), any of a Discrete's ``n`` actions.

    Args:
        game: the game.
        keys: the learners' keys ``(L,)`` (:func:`fuzzytorch.rng.learner_keys`).
        counter: each learner's counter ``(L,)`` (its step).
        dtype: the dtype of continuous actions.

    Returns:
        ``{role: action}``: ``(L,)`` for a one-dimensional Box or a Discrete (int64), ``(L, A)`` otherwise.
    """
    actions = {}
    for r, role in enumerate(game.roles):
        space = game.action_space(role)
        stream = _ACTION_STREAM + 10 * r
        if isinstance(space, Discrete):
            actions[role] = rng.randint(keys, stream, counter, space.n)
            continue
        ranges = space.ranges()
        coords = [lo + (hi - lo) * rng.uniform(keys, stream + i, counter, dtype) for i, (lo, hi) in enumerate(ranges)]
        actions[role] = coords[0] if len(coords) == 1 else torch.stack(coords, dim=-1)
    return actions


def _check_spaces(game: Game) -> None:
    roles = getattr(game, "roles", None)
    if not (isinstance(roles, tuple) and roles and all(isinstance(r, str) for r in roles)):
        _fail(f"game.roles must be a non-empty tuple of names, got {roles!r}")
    for role in roles:
        obs_space, act_space = game.observation_space(role), game.action_space(role)
        if not isinstance(obs_space, Box):
            _fail(f"observation_space({role!r}) must be a Box, got {type(obs_space).__name__}")
        obs_space.ranges()  # finite ranges for a fuzzy agent's sets (raises otherwise)
        if not isinstance(act_space, (Box, Discrete)):
            _fail(f"action_space({role!r}) must be a Box or a Discrete, got {type(act_space).__name__}")
        if isinstance(act_space, Box):
            act_space.ranges()


def _check_observations(game: Game, state: Any, learners: int, dtype: torch.dtype, what: str) -> None:
    obs = game.observe(state)
    if not isinstance(obs, dict) or set(obs) != set(game.roles):
        _fail(f"observe({what}) must be a dict with one entry per role {game.roles}, got {list(obs)}")
    for role, value in obs.items():
        n = len(game.observation_space(role).names)
        if value.shape != (learners, n) or value.dtype != dtype:
            _fail(f"observe({what})[{role!r}] must be {dtype} ({learners}, {n}), got {value.dtype} "
                  f"{tuple(value.shape)}")


def _check_step_result(game: Game, state: Any, actions: dict[str, Tensor], result: Any, dtype: torch.dtype) -> None:
    learners = actions[game.roles[0]].shape[0]
    if not isinstance(result, StepResult):
        _fail(f"step must return a StepResult, got {type(result).__name__}")
    if type(result.state) is not type(state):
        _fail(f"step's state is a {type(result.state).__name__}, the reset's a {type(state).__name__}")
    for name, before, after in zip(state._fields, state, _fields(result.state, learners, "the stepped state"),
                                   strict=True):
        if before.dtype != after.dtype or before.shape != after.shape:
            _fail(f"step changes state.{name} from {before.dtype} {tuple(before.shape)} to {after.dtype} "
                  f"{tuple(after.shape)} (a compiled loop needs a fixed structure)")
    for flag in ("terminated", "truncated"):
        value = getattr(result, flag)
        if value.dtype != torch.bool or value.shape != (learners,):
            _fail(f"step's {flag} must be bool ({learners},), got {value.dtype} {tuple(value.shape)}")
    if bool((result.terminated & result.truncated).any()):
        _fail("step reports a game both terminated and truncated")
    for field in ("reward", "applied"):
        if not isinstance(getattr(result, field), dict) or set(getattr(result, field)) != set(game.roles):
            _fail(f"step's {field} must be a dict with one entry per role {game.roles}")
    for role in game.roles:
        reward, applied, action = result.reward[role], result.applied[role], actions[role]
        if reward.shape != (learners,) or reward.dtype != dtype:
            _fail(f"step's reward[{role!r}] must be {dtype} ({learners},), got {reward.dtype} {tuple(reward.shape)}")
        if applied.shape != action.shape:
            _fail(f"step's applied[{role!r}] must have the action's shape {tuple(action.shape)}, got "
                  f"{tuple(applied.shape)}")
        space = game.action_space(role)
        if isinstance(space, Discrete):
            if applied.dtype != torch.int64:
                _fail(f"step's applied[{role!r}] of a Discrete space must be int64, got {applied.dtype}")
        else:
            low = torch.tensor(space.low, dtype=applied.dtype).squeeze()
            high = torch.tensor(space.high, dtype=applied.dtype).squeeze()
            if not bool(((applied >= low) & (applied <= high)).all()):
                _fail(f"step's applied[{role!r}] leaves the action space's bounds {space.low}, {space.high}")


def _in_bounds(game: Game, state: Any) -> None:
    for role, obs in game.observe(state).items():
        space = game.observation_space(role)
        low = torch.tensor(space.low, dtype=obs.dtype)
        high = torch.tensor(space.high, dtype=obs.dtype)
        outside = ~((obs >= low) & (obs <= high)).all(0)
        if bool(outside.any()):
            names = [n for n, o in zip(space.names, outside.tolist(), strict=True) if o]
            _fail(f"reset's observations of {role!r} leave the observation space's bounds in {names}")


def check_game(game: Game, learners: int = 8, steps: int = 32, seed: int = 0, dtype: torch.dtype | None = None,
               compile: bool = True) -> None:
    """Checks that ``game`` implements the game protocol as the tick, the engine and the adapters use it.

    The properties checked, in order:

    - ``roles`` is a tuple of names; each role's observation space is a :class:`Box` with finite ranges
      (``typical`` where a bound is infinite) and its action space a :class:`Box` or a :class:`Discrete`;
    - ``reset(keys, episode)`` gives a ``NamedTuple`` of tensors with the learners first, and is a pure function
      of the keys and episodes (twice the same; learner ``k`` of the batch is learner ``k`` reset alone);
    - the reset's observations lie within the observation spaces' bounds (``4 × learners`` starts);
    - ``observe`` gives ``{role: (L, n_obs)}`` in the state's dtype;
    - ``steps`` steps with random actions (restarting finished games by :func:`select`): a :class:`StepResult`
      whose next state has the fields, shapes and dtypes of the state, rewards ``(L,)``, bool ends never both
      True, applied actions of the action's shape within the bounds (int64 for a Discrete); the input state is
      not modified; the first and the last learner of the batch play exactly as they do alone;
    - with ``compile``: ``torch.compile(fullgraph=True)`` traces ``reset``, ``observe`` and ``step`` with no graph
      break (no branch on a tensor value, no host sync) and gives the eager numbers.

    Args:
        game: the game.
        learners: the batch size ``L`` (>= 2).
        steps: the steps played.
        seed: the seed of the learners' keys.
        dtype: the floating dtype the game computes in (default: the dtype of its reset's first floating field).
        compile: also trace with ``torch.compile(fullgraph=True)`` (dynamo only, ``backend="eager"``: ~1 s).

    Raises:
        AssertionError: naming the first property the game breaks.

    Examples:
        >>> from fuzzytorch.games.classic import CartPole
        >>> check_game(CartPole(), compile=False)
    """
    if learners < 2:
        raise ValueError(f"learners must be >= 2 (the batch invariance needs a batch), got {learners}")
    _check_spaces(game)
    keys = rng.learner_keys(seed, learners)
    episode = torch.arange(learners, dtype=torch.int64)
    state = game.reset(keys, episode)
    fields = _fields(state, learners, "reset's state")
    if dtype is None:
        floating = [f.dtype for f in fields if f.is_floating_point()]
        dtype = floating[0] if floating else torch.get_default_dtype()
    _same(game.reset(keys, episode), state, "reset twice")
    for k in range(learners):
        _same(_learner(state, k), game.reset(keys[k:k + 1], episode[k:k + 1]), f"learner {k} reset in the batch and "
              "alone")
    many = rng.learner_keys(seed, 4 * learners)
    _in_bounds(game, game.reset(many, torch.arange(4 * learners, dtype=torch.int64)))
    _check_observations(game, state, learners, dtype, "reset's state")

    watched = (0, learners - 1)  # the first learner and the last (a vectorised kernel's tail)
    alone = {k: _learner(state, k) for k in watched}
    counter = torch.zeros(learners, dtype=torch.int64)
    for t in range(steps):
        actions = random_actions(game, keys, counter + t, dtype)
        before = [f.clone() for f in state]
        result = game.step(state, actions)
        _same(state, type(state)(*before), "the state after step (step must not modify its input)")
        _check_step_result(game, state, actions, result, dtype)
        _check_observations(game, result.state, learners, dtype, "step's state")
        done = result.terminated | result.truncated
        episode = episode + done.to(torch.int64)
        restarted = select(done, game.reset(keys, episode), result.state)
        for k in watched:
            one = game.step(alone[k], {role: a[k:k + 1] for role, a in actions.items()})
            _same(_learner(result.state, k), one.state, f"learner {k} stepped in the batch and alone (step {t})")
            alone[k] = select(done[k:k + 1], game.reset(keys[k:k + 1], episode[k:k + 1]), one.state)
        state = restarted

    if compile:
        _check_compiles(game, keys, episode, state, random_actions(game, keys, counter + steps, dtype))


def _check_compiles(game: Game, keys: Tensor, episode: Tensor, state: Any, actions: dict[str, Tensor]) -> None:
    def tick(state: Any, actions: dict[str, Tensor], keys: Tensor, episode: Tensor) -> tuple:
        result = game.step(state, actions)
        done = result.terminated | result.truncated
        return select(done, game.reset(keys, episode + 1), result.state), game.observe(result.state), result

    compiled = torch.compile(tick, fullgraph=True, backend="eager")
    try:
        got = compiled(state, actions, keys, episode)
    except Exception as error:  # dynamo's errors are many types; the message says where the graph broke
        _fail(f"torch.compile(fullgraph=True) cannot trace reset/observe/step: {type(error).__name__}: {error}")
    want = tick(state, actions, keys, episode)
    _same(got[0], want[0], "the compiled and the eager tick's state")
    for role in game.roles:
        _same((got[1][role], got[2].reward[role]), (want[1][role], want[2].reward[role]),
              f"the compiled and the eager tick's observation and reward of {role!r}")
