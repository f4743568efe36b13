"""Typed configuration: the schemas behind ``conf/`` (Hydra structured configs) and their validation.

The one owner of a run's configuration: composition (:func:`to_config`), the rebuild from a checkpoint's dict
(:func:`config_from_dict`), the resume merge (:func:`resume_config`, :func:`check_resumable`) and the resolved
defaults (:attr:`TrainConfig.schedule_length`).  Every section is a dataclass whose ``__post_init__`` checks ranges
and raises ``ValueError("<key> must be in <range>, got <value>")``; ``OmegaConf.to_object`` runs them right after
composition, before anything is built, and :data:`~fuzzytorch.training.bounds.BOUNDS` adds the physical and
numerical limits of a run.  An unknown key (``+train.epsiodes=5``) is refused, naming the nearest known one.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from omegaconf import MISSING

from fuzzytorch import paper
from fuzzytorch._checks import check_choice, check_range
from fuzzytorch.agents import METHODS, QLFISConfig
from fuzzytorch.games import PursuitEvasion
from fuzzytorch.training.bounds import BOUNDS, MAX_EXTENT, MAX_LEARNERS, MAX_THREADS, VALIDATED_BUDGETS
from fuzzytorch.training.checkpoint import CheckpointError, completed_episodes, read_checkpoint
from fuzzytorch.training.game_configs import GAMES, TwoCarHooks


@dataclass
class GameConfig(TwoCarHooks):
    """The game (§4, §6.1); ``case`` 1, 2 (eqs. (42)–(46)) or 3 (case 1 with both players learning)."""

    name: str = "case1"
    case: int = 1
    learners: str = "pursuer"  # which roles learn: "pursuer", "evader" or "both" (case 3)
    pursuer_speed: float = 2.0
    pursuer_wheelbase: float = 0.3
    pursuer_max_steer: float = 0.5
    evader_speed: float = 1.0
    evader_wheelbase: float = 0.3
    evader_max_steer: float = 1.0
    time_step: float = 0.1
    capture_radius: float = 0.1
    max_steps: int = 600
    capture: str = "sampled"  # "swept": the closest approach within a step (PursuitEvasion's capture)
    # The learning roles whose actor and critic also see the distance D (§8's future work, game=case3_distance),
    # with n_mfs sets over [0, distance_range] m (null: 2 d, twice the turn distance d of eq. (46))
    distance_input: list[str] = field(default_factory=list)
    distance_range: float | None = None

    def __post_init__(self) -> None:
        check_choice("game", "learners", self.learners, ("pursuer", "evader", "both"))
        try:
            game = self.build()
        except ValueError as error:
            raise ValueError(f"game.{error}") from None
        # case 3 *is* case 1's game with both players learning (or, to test a learned evader alone, the evader)
        if (self.learners == "pursuer" if self.case == 3 else self.learners == "both"):
            allowed = ("'both' or 'evader' (case 3 is the game in which both players learn; 'evader': the evader "
                       "alone, against the classical pursuer)") if self.case == 3 else (
                f"'pursuer' or 'evader' (one player learns in case {self.case}; both learn in game=case3)")
            raise ValueError(f"game.learners must be {allowed}, got {self.learners!r}")
        self.distance_input = list(self.distance_input)
        for role in self.distance_input:
            if role not in self.learning_roles:
                raise ValueError(f"game.distance_input lists the roles that learn with the distance as an input, "
                                 f"a subset of {list(self.learning_roles)} (game.learners={self.learners}), "
                                 f"got {role!r}")
        if self.distance_range is None:
            self.distance_range = 2.0 * game.turn_distance
        check_range("game", "distance_range", self.distance_range, 0, None, low_open=True)

    def build(self) -> PursuitEvasion:
        """The game's rules."""
        fields = {f.name for f in dataclasses.fields(PursuitEvasion)}
        return PursuitEvasion(**{k: v for k, v in dataclasses.asdict(self).items() if k in fields})

    @property
    def learning_roles(self) -> tuple[str, ...]:
        return ("pursuer", "evader") if self.learners == "both" else (self.learners,)


@dataclass
class TrainConfig:
    """The training budget and the training starts (§6: "randomly chosen from a set of 64 positions").

    The 64 starts are the centres of an ``start_grid × start_grid`` grid over ``[-start_extent, start_extent]²``
    (spacing 2.5 m by default: ±1.25, ±3.75, ±6.25, ±8.75), so none of them is an evaluation start.
    """

    episodes: int = 1000
    stop_after: int | None = None  # pause every learner after this many episodes (checkpoint; resume later)
    # The "Max. Episodes" of eqs. (38)-(39): the learning rates reach their end values after this many episodes and
    # keep them (null: `episodes`).  A resumed run whose budget grows keeps its checkpoint's (training/checkpoint.py)
    schedule_episodes: int | None = None
    start_grid: int = 8
    start_extent: float = 10.0
    checkpoint_every: int = 100  # episodes (of the slowest learner) between checkpoints
    progress: bool = True  # a progress bar when stderr is a terminal
    # The engine plays up to `chunk` ticks per call, compiled (true, whatever the budget: a paused, grown or batched
    # run plays the same numbers) or eagerly (false; also when the compile fails); `threads`: see bounds.py
    chunk: int = 64
    compile: bool = True
    threads: int = 1

    def __post_init__(self) -> None:
        check_range("train", "episodes", self.episodes, 1, None)
        if self.stop_after is not None:
            check_range("train", "stop_after", self.stop_after, 1, self.episodes)
        if self.schedule_episodes is not None:
            check_range("train", "schedule_episodes", self.schedule_episodes, 1, None)
        check_range("train", "start_grid", self.start_grid, 1, 64)
        check_range("train", "start_extent", self.start_extent, 0, None, low_open=True)
        check_range("train", "checkpoint_every", self.checkpoint_every, 1, None)
        check_range("train", "chunk", self.chunk, 1, 4096)
        self.compile = True if self.compile is None else self.compile  # None: older runs' "decide by the budget"
        check_range("train", "threads", self.threads, 1, MAX_THREADS)

    @property
    def schedule_length(self) -> int:
        """The "Max. Episodes" of eqs. (38)–(39): ``schedule_episodes``, or ``episodes`` when unset."""
        return self.schedule_episodes or self.episodes


@dataclass
class EvalConfig:
    """Evaluation.

    ``positions``: the reported evaluation starts (default: the paper's four for the case).  ``every``: episodes
    between greedy evaluations of each learner on ``select_positions`` to keep its best controller (0: off).
    The default selection starts are 16 of the training starts, so the reported starts never choose the "best".
    """

    every: int = 25
    positions: list[Any] | None = None  # [[x, y], ...]; checked and converted to floats below
    select_positions: list[Any] | None = None
    # Games other than the two cars: the periodic evaluation's fixed starts of the game (mean greedy return), and
    # the episodes of Gymnasium's own env (seeds 10_000 + i) that score each final controller (results.json's
    # final_returns; 0: none)
    select_starts: int = 10
    final_episodes: int = 100

    def __post_init__(self) -> None:
        check_range("eval", "every", self.every, 0, None)
        check_range("eval", "select_starts", self.select_starts, 1, None)
        check_range("eval", "final_episodes", self.final_episodes, 0, None)
        for key in ("positions", "select_positions"):
            value = getattr(self, key)
            if value is None:
                continue
            try:
                pairs = [[float(x), float(y)] for x, y in value]
            except (TypeError, ValueError):
                pairs = []
            if not pairs or not all(math.isfinite(c) for p in pairs for c in p):
                raise ValueError(f"eval.{key} must be a non-empty list of [x, y] pairs, got {value!r}")
            setattr(self, key, pairs)


@dataclass
class LogConfig:
    """Logging: TensorBoard's per-learner curves and histograms, and the progress lines."""

    per_learner_max: int = 8  # per-learner TensorBoard curves when learners <= this
    histograms_every: int = 100  # episodes between histograms of the fuzzy parameters
    # When stderr is not a terminal, a progress line every this many episodes instead of the bar (null: about 20
    # lines a run)
    progress_every: int | None = None
    # learners to follow in detail (`log.learners=[1,5]`): at each of their episode ends, TensorBoard scalars of
    # their actor's consequents, centres and widths, TD error and share of clipped actions (`learner_<k>/…`)
    learners: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        check_range("log", "per_learner_max", self.per_learner_max, 0, None)
        check_range("log", "histograms_every", self.histograms_every, 1, None)
        if self.progress_every is not None:
            check_range("log", "progress_every", self.progress_every, 1, None)
        if not all(isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in self.learners):
            raise ValueError(f"log.learners must be a list of learner indices >= 0, got {list(self.learners)!r}")
        self.learners = list(self.learners)


@dataclass
class Config:
    """The whole run: ``python train.py game=case2 method=qlfis learners=32 seed=0``."""

    game: Any = MISSING  # GameConfig (the two cars) or a schema of GAMES (training/game_configs.py): `game=…`
    method: Any = MISSING  # a schema of fuzzytorch.agents.METHODS, chosen by the `method` config group
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    log: LogConfig = field(default_factory=LogConfig)
    learners: int = 1
    seed: int = 0
    device: str = "cpu"
    dtype: str = "float64"
    resume: str | None = None

    def __post_init__(self) -> None:
        if self.method is MISSING or self.method == MISSING:  # built in code without a method: QLFIS
            self.method = QLFISConfig()
        if self.game is MISSING or self.game == MISSING:  # built in code without a game: case 1
            self.game = GameConfig()
        check_range("", "learners", self.learners, 1, MAX_LEARNERS)
        check_range("", "seed", self.seed, 0, (1 << 31) - 1)
        check_choice("", "dtype", self.dtype, ("float32", "float64"))
        for k in self.log.learners:
            check_range("log", "learners", k, 0, self.learners - 1)
        if getattr(self.game, "distance_input", None) and not METHODS[self.method.name].distance_input:
            able = sorted(k for k, m in METHODS.items() if m.distance_input)
            raise ValueError(f"game.distance_input={self.game.distance_input} needs a method whose actor can take "
                             f"the distance as an input, one of {able}; got method={self.method.name}")
        if not (self.device == "cpu" or self.device.startswith("cuda")):
            raise ValueError(f"device must be 'cpu' or 'cuda[:N]', got {self.device!r}")
        if self.device.startswith("cuda"):
            import torch

            if not torch.cuda.is_available():
                raise ValueError(f"device={self.device} but CUDA is not available here; use device=cpu")
        self.game.check_method(self.method)  # before the method's own check: it may read the two-car game's fields
        check = METHODS[self.method.name].check if self.method.name in METHODS else None
        if check is not None:
            check(self)
        self._check_finite()
        self._check_bounds()
        if isinstance(self.game, GameConfig):
            self._check_starts()
        validated = VALIDATED_BUDGETS.get(self.method.name) if isinstance(self.game, GameConfig) else None
        if validated is not None and self.train.schedule_length < validated[0]:  # validated on the two-car game
            logging.getLogger("fuzzytorch").warning(
                "method=%s was validated at train.episodes=%d (%s), not at %d: %s", self.method.name, validated[0],
                validated[1], self.train.schedule_length, validated[2])

    def _check_finite(self) -> None:
        """Every float setting of every section is finite (keys without a range too, e.g. ``initial_consequents``)."""
        for section in ("game", "method", "train", "eval", "log"):
            node = getattr(self, section)
            for f in dataclasses.fields(node):
                value = getattr(node, f.name)
                if isinstance(value, float) and not math.isfinite(value):
                    raise ValueError(f"{section}.{f.name} must be a finite number, got {value!r}")

    def _check_bounds(self) -> None:
        """:data:`~fuzzytorch.training.bounds.BOUNDS`: the physical and numerical limits of a run, with reasons."""
        for key, (low, high, low_open, why) in BOUNDS.items():
            section, name = key.split(".")
            value = getattr(getattr(self, section), name, None)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            if not (value > low if low_open else value >= low) or value > high:
                left = "(" if low_open else "["
                raise ValueError(f"{key} must be in {left}{low:g}, {high:g}] ({why}), got {value!r}")
        for key in ("positions", "select_positions"):
            for x, y in getattr(self.eval, key) or []:
                if max(abs(x), abs(y)) > MAX_EXTENT:
                    raise ValueError(f"eval.{key} must lie within ±{MAX_EXTENT:g} m of the origin (the game's "
                                     f"distances must stay floats its sets resolve), got [{x:g}, {y:g}]")

    def _check_starts(self) -> None:
        """No reported or selection start within the capture radius of the pursuer's start: such a game ends
        before it begins, and its "capture time" would mean nothing."""
        game = self.game.build()
        (px, py), radius = game.pursuer_start, game.capture_radius
        for key, starts in (("eval.positions", self.evaluation_positions()),
                            ("eval.select_positions", self.eval.select_positions)):
            for x, y in starts or []:
                if math.hypot(x - px, y - py) <= radius:
                    raise ValueError(f"{key} must be farther than the capture radius ({radius:g} m) from the "
                                     f"pursuer's start ({px:g}, {py:g}), got [{x:g}, {y:g}]")

    def evaluation_positions(self) -> list[list[float]]:
        """The reported evaluation starts of the two-car game: ``eval.positions``, or the paper's four for the case
        (Tables II, IV); none for other games."""
        if self.eval.positions is not None:
            return self.eval.positions
        if not isinstance(self.game, GameConfig):
            return []
        return [list(start) for start in paper.EVALUATION_STARTS[self.game.case]]


def game_schema(name: str | None) -> type:
    """The schema of the game configuration named ``name`` (the two-car :class:`GameConfig` for any other name)."""
    return GAMES.get(name, GameConfig)


def register_configs() -> None:
    """Register the schemas with Hydra's ConfigStore (``conf/`` files extend them)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)
    cs.store(group="game", name="base_game", node=GameConfig)
    for name, schema in GAMES.items():
        cs.store(group="game", name=f"base_{name}", node=schema)
    for name, method in METHODS.items():
        cs.store(group="method", name=f"base_{name}", node=method.schema)


def command_line_overrides(cfg: Any) -> dict[str, Any]:
    """The settings this Hydra job's command line gave, as ``{dotted key: value}`` (values as composed, so typed),
    config groups as ``{"game": "case2"}``: what :func:`resume_config` puts on top of a checkpoint's
    configuration."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    out: dict[str, Any] = {}
    for override in HydraConfig.get().overrides.task:
        key, _, value = override.partition("=")
        key = key.lstrip("+~")
        if key in ("game", "method"):
            out[key] = value
        else:
            node = OmegaConf.select(cfg, key)
            out[key] = OmegaConf.to_container(node) if OmegaConf.is_config(node) else node
    return out


SECTIONS = {"game": GameConfig, "train": TrainConfig, "eval": EvalConfig, "log": LogConfig}


def known_keys(method: str | None = None) -> list[str]:
    """Every setting's dotted key (``train.episodes``), the method's for ``method`` (or every method's)."""
    keys = [f.name for f in dataclasses.fields(Config)]
    keys += [f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in dataclasses.fields(cls) if s != "game"]
    keys += sorted({f"game.{f.name}" for cls in {GameConfig, *GAMES.values()} for f in dataclasses.fields(cls)})
    schemas = [METHODS[method].schema] if method in METHODS else [m.schema for m in METHODS.values()]
    keys += sorted({f"method.{f.name}" for schema in schemas for f in dataclasses.fields(schema)})
    return keys


def nearest(name: str, choices: list[str]) -> str | None:
    """The choice closest to a mistyped ``name`` (None if none is close)."""
    import difflib

    leaf = {c.rsplit(".", 1)[-1]: c for c in choices}
    match = difflib.get_close_matches(name, choices, n=1, cutoff=0.6) or [
        leaf[m] for m in difflib.get_close_matches(name.rsplit(".", 1)[-1], list(leaf), n=1, cutoff=0.6)]
    return match[0] if match else None


def unknown_key_message(key: str, method: str | None = None) -> str:
    """``"<key> is not a setting; did you mean <nearest>?"`` (or the settings of its section)."""
    known = known_keys(method)
    guess = nearest(key, known)
    if guess is not None:
        return f"{key} is not a setting; did you mean {guess}?"
    section = key.split(".", 1)[0]
    siblings = [k for k in known if k.startswith(section + ".")]
    hint = f"the settings of {section} are {', '.join(siblings)}" if siblings else "see conf/config.yaml"
    return f"{key} is not a setting ({hint})"


def check_known_keys(data: dict) -> None:
    """Refuse a composed configuration (as a plain dict) holding a key no schema has (``+train.epsiodes=5``,
    ``+foo=1``), naming the nearest known key."""
    method = data.get("method", {}).get("name") if isinstance(data.get("method"), dict) else None
    known = set(known_keys(method))
    for key, value in data.items():
        if key == "hydra":
            continue
        if key not in known:
            raise ValueError(unknown_key_message(key, method))
        if isinstance(value, dict) and key in (*SECTIONS, "method"):
            for sub in value:
                if f"{key}.{sub}" not in known:
                    raise ValueError(unknown_key_message(f"{key}.{sub}", method))


def to_config(cfg: Any) -> Config:
    """A composed ``DictConfig`` (or a ``Config``) as a validated :class:`Config` of plain dataclasses; a key no
    schema has, or a value out of range, raises ``ValueError`` naming it."""
    if isinstance(cfg, Config):
        return cfg
    from omegaconf import OmegaConf

    check_known_keys(OmegaConf.to_container(cfg, resolve=False))
    obj = OmegaConf.to_object(cfg)
    if isinstance(obj, dict):  # composed without the schema (e.g. a bare yaml): build the dataclasses here
        obj = config_from_dict(obj)
    return obj


def config_from_dict(data: dict) -> Config:
    """Rebuild a :class:`Config` from ``dataclasses.asdict(config)`` (as stored in checkpoints) or a plain dict of
    its sections; a key no schema has raises ``ValueError``."""
    check_known_keys(data)
    kwargs = {k: v for k, v in data.items() if k not in (*SECTIONS, "method")}
    kwargs.update({k: cls(**data[k]) for k, cls in SECTIONS.items() if k in data and k != "game"})
    if "game" in data:
        kwargs["game"] = game_schema(data["game"].get("name"))(**data["game"])
    method = data["method"]
    return Config(method=METHODS[method["name"]].schema(**method), **kwargs)


# ---------------------------------------------------------------------------------------------- resuming
# The settings a resumed run may change; every other one is part of what the learners learned.  train.episodes may
# only grow; the learning-rate schedule keeps its length (train.schedule_episodes) so that a grown run continues as
# the same run would have.
RESUMABLE = ("train.episodes", "train.stop_after", "train.checkpoint_every", "train.progress", "train.chunk",
             "train.compile", "train.threads", "eval.positions", "log.*", "device", "resume")


def saved_config(payload: dict, path: str | os.PathLike) -> Config:
    """The configuration a checkpoint's ``payload`` (of file ``path``) was written with; a configuration this
    version cannot use raises :class:`~fuzzytorch.training.checkpoint.CheckpointError`."""
    try:
        return config_from_dict(payload["config"])
    except (KeyError, TypeError, ValueError) as error:
        raise CheckpointError(path, f"holds a configuration this version cannot use ({error})") from None


def _flat(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flat(value, name + "."))
        else:
            out[name] = value
    return out


def _resumable(key: str) -> bool:
    return any(key == k or (k.endswith(".*") and key.startswith(k[:-1])) for k in RESUMABLE)


def check_resumable(payload: dict, cfg: Config, path: str | os.PathLike) -> None:
    """Refuse, naming the setting, a configuration that the checkpoint in ``payload`` cannot continue.

    Allowed: the settings in :data:`RESUMABLE`, with ``train.episodes`` at least the checkpoint's and
    ``train.stop_after`` beyond the episodes already played; the learning-rate schedule must keep its length.
    """
    if payload.get("kind") == "best":
        raise CheckpointError(path, "is a best.pt (each learner's best controller, to look at); resume from the "
                                    "run's last.pt")
    saved_cfg = saved_config(payload, path)
    saved, current = _flat(dataclasses.asdict(saved_cfg)), _flat(dataclasses.asdict(cfg))
    changed = [k for k in sorted(saved.keys() | current.keys())
               if not _resumable(k) and k != "train.schedule_episodes" and saved.get(k) != current.get(k)]
    if changed:
        differences = ", ".join(f"{k}={saved.get(k)!r} there, {current.get(k)!r} here" for k in changed)
        raise CheckpointError(path, f"cannot resume a run with other settings: {differences}. A checkpoint "
                                    f"continues its own run; only {', '.join(RESUMABLE)} may change")
    if cfg.train.episodes < saved_cfg.train.episodes:
        raise CheckpointError(path, f"train.episodes={cfg.train.episodes} is below the checkpoint's "
                                    f"{saved_cfg.train.episodes}: a budget can grow on resume, not shrink")
    length, saved_length = cfg.train.schedule_length, saved_cfg.train.schedule_length
    if length != saved_length:
        raise CheckpointError(path, f"train.schedule_episodes: the checkpoint's learning rates (eqs. (38)-(39)) "
                                    f"decrease over {saved_length} episodes, this run's over {length}; pass "
                                    f"train.schedule_episodes={saved_length} to grow the budget (train.py's "
                                    "resume= does)")
    done = completed_episodes(payload, path)
    if cfg.train.stop_after is not None and cfg.train.stop_after <= done:
        raise CheckpointError(path, f"train.stop_after={cfg.train.stop_after}, but the checkpoint has played "
                                    f"{done} episodes already; give a later stop or none")


def resume_config(checkpoint: str | os.PathLike, overrides: Mapping[str, Any] | None = None,
                  payload: dict | None = None) -> Config:
    """The configuration that continues the run of ``checkpoint``: its own, with ``overrides`` on top.

    ``overrides`` maps dotted keys to values (``{"train.episodes": 2000}``); ``"game"`` and ``"method"`` map to a
    config group's name, which must be the checkpoint's.  The checkpoint's pause (``train.stop_after``) is not
    carried over, and its learning-rate schedule keeps its length when the budget grows
    (``train.schedule_episodes``), so the resumed run is the run that a larger budget would have given.  Raises
    :class:`~fuzzytorch.training.checkpoint.CheckpointError` for a bad file or a change :func:`check_resumable`
    refuses.  ``payload``: the checkpoint's content when it was read already (it is read once).

    Examples::

        cfg = resume_config("outputs/2026-01-01/12-00-00/last.pt", {"train.episodes": 2000})
        run(cfg, "outputs/2026-01-01/12-00-00")
    """
    from omegaconf import OmegaConf

    if payload is None:
        payload = read_checkpoint(checkpoint)
    saved = saved_config(payload, checkpoint)
    data = dataclasses.asdict(saved)
    data["train"]["schedule_episodes"] = saved.train.schedule_length
    data["train"]["stop_after"] = None
    data["resume"] = str(checkpoint)
    conf = OmegaConf.structured(Config)
    conf.method = OmegaConf.structured(METHODS[data["method"]["name"]].schema)
    conf.game = OmegaConf.structured(game_schema(data["game"].get("name")))
    conf = OmegaConf.merge(conf, data)
    for key, value in (overrides or {}).items():
        if key in ("game", "method"):
            if value != data[key]["name"]:
                raise CheckpointError(checkpoint, f"is a checkpoint of {key}={data[key]['name']}, not "
                                                  f"{key}={value}; a checkpoint continues its own run")
        elif key != "resume":
            OmegaConf.update(conf, key, value, merge=False)
    cfg = to_config(conf)
    check_resumable(payload, cfg, checkpoint)
    return cfg
