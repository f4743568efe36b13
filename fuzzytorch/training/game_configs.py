"""The configurations of the games besides the two cars (whose :class:`~fuzzytorch.training.config.GameConfig` is the
paper's): Gymnasium's classic control batched in torch (``game=pendulum``, ``mountain_car_continuous``,
``cartpole``) and any Gymnasium env through ``gymnasium.vector`` (``game=gymnasium game.id=Acrobot-v1``).

Each schema answers what the trainer asks of a game's configuration: the game of the protocol it plays
(``protocol_game``), the roles that learn (every role: these games have no strategies), how the periodic evaluation
scores a controller (the mean greedy return over ``eval.select_starts`` fixed starts, :class:`ReturnScoring`) and
whether a method can serve the game (``check_method``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fuzzytorch._checks import check_input_names, check_mirror, check_range, check_set_counts
from fuzzytorch.agents.inputs import input_names
from fuzzytorch.games import classical_policies
from fuzzytorch.games.two_cars import NAMES, TwoCarGame
from fuzzytorch.training.multi_pursuer import MultiPursuerGameConfig


def check_action_space(method: str, game: str, space: Any, two_cars: bool = False) -> None:
    """Refuses (``ValueError``) a method that cannot serve a game's action space ``space`` (a
    :class:`~fuzzytorch.games.protocol.Box` or :class:`~fuzzytorch.games.protocol.Discrete`): a method for a
    discrete action (``fql``) serves a ``Discrete`` space and nothing else; the fuzzy actor-critics (the methods
    whose inputs come from the observation space) a continuous action; a method whose inputs are fixed to the
    two-car game's (δ, δ̇) that game only (``two_cars``)."""
    from fuzzytorch.agents import METHODS
    from fuzzytorch.games.protocol import Discrete

    entry = METHODS[method]
    continuous = sorted(k for k, m in METHODS.items() if m.observation_inputs)
    discrete = sorted(k for k, m in METHODS.items() if m.discrete_action)
    if not isinstance(space, Discrete):
        if entry.discrete_action:
            raise ValueError(f"method={method} needs a discrete action; game={game} has {space}: use one of "
                             f"{continuous}")
        if not (two_cars or entry.observation_inputs):
            raise ValueError(f"method={method} plays the two-car game only; game={game} (a continuous action) takes "
                             f"one of {continuous}")
    elif entry.observation_inputs:
        raise ValueError(f"method={method} needs a continuous action; game={game} has {space}: use one of {discrete}")
    elif not entry.discrete_action:
        raise ValueError(f"method={method} plays the two-car game only; game={game} (a discrete action) takes one "
                         f"of {discrete}")


class TwoCarHooks:
    """What the trainer asks of the two-car game's configuration (:class:`~fuzzytorch.training.config.GameConfig`,
    which holds the fields)."""

    def check_method(self, method: Any) -> None:
        """Every method but those for a discrete action (``fql``) plays the two cars (their steering is continuous)."""
        from fuzzytorch.games.protocol import Box

        limit = self.build().max_steer("pursuer")
        check_action_space(method.name, self.name, Box(("steer",), (-limit,), (limit,)), two_cars=True)
        check_input_names(method, self.name, {role: NAMES for role in self.learning_roles})
        check_set_counts(method, self.name, {role: ("delta", "delta_dot", "D") if role in self.distance_input
                                             else ("delta", "delta_dot") for role in self.learning_roles})

    def protocol_game(self, cfg: Any, dtype: Any) -> TwoCarGame:
        """The game of the protocol that the trainer plays: the rules, with the evader's training starts."""
        from fuzzytorch.training.scoring import training_starts

        train = cfg.train
        return TwoCarGame(self.build(), tuple(map(tuple, training_starts(train.start_grid, train.start_extent))),
                          dtype, tuple(self.distance_input), self.distance_range)

    def strategies(self, game: TwoCarGame) -> dict[str, Any]:
        """The policies of the roles that do not learn: the classical pursuer and evader."""
        return dict(zip(game.roles, classical_policies(game.rules), strict=True))

    def scoring(self, cfg: Any, game: TwoCarGame, strategies: dict[str, Any], dtype: Any, device: Any) -> Any:
        """How the periodic evaluation scores a controller: capture times from the selection starts."""
        from fuzzytorch.training.scoring import CaptureScoring, default_select_positions

        positions = cfg.eval.select_positions or default_select_positions(cfg.train.start_grid,
                                                                           cfg.train.start_extent)
        return CaptureScoring(game, positions, cfg.learners, dtype, device)


class _ReturnGame:
    """What the games scored by their return share."""

    name: str

    @property
    def learning_roles(self) -> tuple[str, ...]:
        return ("agent",)

    def strategies(self, game: Any) -> dict[str, Any]:
        """No role is played by a strategy: every role learns."""
        return {}

    def scoring(self, cfg: Any, game: Any, strategies: dict[str, Any], dtype: Any, device: Any) -> Any:
        """The mean greedy return over ``cfg.eval.select_starts`` fixed starts of the game."""
        from fuzzytorch.training.scoring import ReturnScoring

        return ReturnScoring(game, cfg.learners, cfg.eval.select_starts, strategies, game.max_steps, device)

    def check_method(self, method: Any) -> None:
        """Whether ``method`` serves this game's action space (:func:`check_action_space`) and, if it is mirror
        symmetric, the game has a mirror (:func:`check_mirror`)."""
        check_action_space(method.name, self.name, self.action_space_probe())
        check_mirror(method, self.name, self.has_mirror())
        game = self.protocol_game(None, None)
        check_input_names(method, self.name, {role: input_names(game.observation_space(role)) for role in game.roles})
        check_set_counts(method, self.name, {role: tuple(game.agent_inputs(role) if hasattr(game, "agent_inputs")
                                                         else game.observation_space(role).names)
                                             for role in game.roles})

    def action_space_probe(self) -> Any:
        game = self.protocol_game(None, None)
        return game.action_space(game.roles[0])

    def has_mirror(self) -> bool:
        return hasattr(self.protocol_game(None, None), "mirrored")



@dataclass
class ClassicGameConfig(_ReturnGame):
    """Gymnasium's classic control in torch (:mod:`fuzzytorch.games.classic`): ``name`` is ``pendulum``,
    ``mountain_car_continuous`` or ``cartpole``; ``max_steps`` replaces Gymnasium's time limit (null: keep it)."""

    name: str = "pendulum"
    max_steps: int | None = None

    def __post_init__(self) -> None:
        from fuzzytorch.games.classic import GAMES as CLASSIC

        if self.name not in CLASSIC:
            raise ValueError(f"game.name must be one of {sorted(CLASSIC)}, got {self.name!r}")
        if self.max_steps is not None:
            check_range("game", "max_steps", self.max_steps, 1, None)

    def protocol_game(self, cfg: Any, dtype: Any) -> Any:
        import torch

        from fuzzytorch.games.classic import GAMES as CLASSIC

        limit = {} if self.max_steps is None else {"max_steps": self.max_steps}
        return CLASSIC[self.name](**limit, dtype=dtype or torch.float64)


@dataclass
class GymnasiumGameConfig(_ReturnGame):
    """Any Gymnasium env by its id, played through ``gymnasium.vector`` (one env per learner; eager, one tick per
    engine call: the env is not a torch function), e.g. ``game=gymnasium game.id=Acrobot-v1``."""

    name: str = "gymnasium"
    id: str = "Acrobot-v1"
    max_steps: int | None = None

    def __post_init__(self) -> None:
        import gymnasium

        if self.id not in gymnasium.registry:
            raise ValueError(f"game.id must be a registered Gymnasium id (e.g. Acrobot-v1, Pendulum-v1), got "
                             f"{self.id!r}")
        if self.max_steps is not None:
            check_range("game", "max_steps", self.max_steps, 1, None)

    def action_space_probe(self) -> Any:
        import gymnasium

        from fuzzytorch.games.vector import _space

        return _space(gymnasium.make(self.id).action_space, "action")

    def has_mirror(self) -> bool:
        return False  # a user's env: no known mirror

    def scoring(self, cfg: Any, game: Any, strategies: dict[str, Any], dtype: Any, device: Any) -> Any:
        """The mean greedy return over ``cfg.eval.select_starts`` episodes of Gymnasium's env, fixed seeds."""
        from fuzzytorch.training.scoring import GymnasiumScoring

        return GymnasiumScoring(self.id, cfg.learners, cfg.eval.select_starts, dtype, self.max_steps)

    def protocol_game(self, cfg: Any, dtype: Any) -> Any:
        import torch

        from fuzzytorch.games.vector import GymnasiumVectorGame

        learners, seed = (cfg.learners, cfg.seed) if cfg is not None else (1, 0)
        return GymnasiumVectorGame(self.id, learners, seed, dtype or torch.float64, self.max_steps)


GAMES: dict[str, type] = {name: ClassicGameConfig for name in ("pendulum", "mountain_car_continuous", "cartpole")}
GAMES["gymnasium"] = GymnasiumGameConfig
GAMES["multi_pursuer"] = MultiPursuerGameConfig  # several pursuers, a faster evader (training/multi_pursuer.py)
