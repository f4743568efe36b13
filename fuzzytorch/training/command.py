"""``python train.py``: the command line, checked before Hydra writes anything, and the run's record.

:func:`main` composes the command line's configuration with Hydra's compose API first (every job of a ``-m`` sweep
too), so that a bad value, an unknown key (``+train.epsiodes=5``), an unknown option (``game=case9``) or a run
directory that cannot hold the run gets one line on stderr that names it (with the nearest known name) and exit
code 2, before Hydra creates a directory.  Then Hydra runs the job.  Hydra itself writes nothing into the run
directory but the directory (``hydra.output_subdir: null`` and a console-only log in ``conf/config.yaml``): once
:func:`~fuzzytorch.training.run` holds it, :func:`record_run` writes ``.hydra/`` (``config.yaml``: the
configuration that runs, the resumed one included; ``overrides.yaml``; ``hydra.yaml``) and starts ``train.log``.
A run refused after Hydra created its directory removes that directory again if it is empty.
"""

from __future__ import annotations

import dataclasses
import difflib
import logging
import logging.handlers
import re
import sys
from pathlib import Path
from typing import Any

from fuzzytorch._io import write_text
from fuzzytorch.training.config import Config, register_configs, to_config, unknown_key_message
from fuzzytorch.training.rundir import RunRefused, check_run_directory

log = logging.getLogger("fuzzytorch")
_TYPES = {"Integer": "an integer", "Float": "a number", "Boolean": "true or false", "Bool": "true or false",
          "String": "a string"}
# The run directory this process checked before Hydra ran, and whether it existed then.
_checked: dict[str, Any] = {}


def explain(error: BaseException, config_dir: Path) -> str:
    """One line for an error of Hydra's composition: the parameter, and the nearest known names or the type."""
    from hydra.errors import MissingConfigException, OverrideParseException

    text = str(error)
    if isinstance(error, MissingConfigException):
        found = re.search(r"Could not find '([^']+)/([^']+)'", text)
        if found:
            group, name = found.groups()
            options = sorted(p.stem for p in (config_dir / group).glob("*.yaml"))
            guess = difflib.get_close_matches(name, options, n=1, cutoff=0.5)
            hint = f"did you mean {group}={guess[0]}? " if guess else ""
            return f"{group}={name}: no such {group}; {hint}(one of {', '.join(options)})"
    if isinstance(error, OverrideParseException):
        found = re.search(r"Error parsing override '(.*)'", text)
        line = found.group(1) if found else text.splitlines()[0]
        return (f"cannot read the override {line!r}: quote a value with spaces or brackets for Hydra, e.g. "
                f"key='a (b)' (and quote that for the shell)")
    cause = error.__cause__
    key = getattr(cause, "full_key", None)
    if key:
        message = str(getattr(cause, "msg", cause)).splitlines()[0]
        if "not in" in message or "Could not override" in text or type(cause).__name__ in (
                "ConfigAttributeError", "ConfigKeyError"):
            return unknown_key_message(key)
        converted = re.search(r"Value '(.*)' (?:of type '\w+' could not be converted to|is not a valid) (\w+)",
                              message)
        if converted:
            kind = converted.group(2).capitalize()
            return f"{key} must be {_TYPES.get(kind, kind)}, got {converted.group(1)!r}"
        return f"{key}: {message}"
    found = re.search(r"full_key: (\S+)", text)  # a key a config file sets that its schema lacks
    if found:
        lines = text.strip().splitlines()
        where = re.match(r"In '([^']+)'", text)
        return f"{found.group(1)}: {lines[1].strip() if len(lines) > 1 else lines[0]}" + (
            f" (set by conf/{where.group(1)}.yaml)" if where else "")
    return text.strip().splitlines()[0] if text.strip() else type(error).__name__


def _jobs(overrides: list[str], multirun: bool) -> list[list[str]]:
    """The override lists to check: the command line's, or for a sweep each value of each swept key (the others at
    their first value)."""
    if not multirun:
        return [overrides]
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(overrides)
    choices = []
    for o in parsed:
        if o.is_sweep_override():
            prefix = "++" if o.is_force_add() else "+" if o.is_add() else ""
            choices.append([f"{prefix}{o.get_key_element()}={v}" for v in o.sweep_string_iterator()])
        else:
            choices.append([o.input_line])
    jobs = [[c[0] for c in choices]]
    for i, values in enumerate(choices):
        jobs += [[*jobs[0][:i], v, *jobs[0][i + 1:]] for v in values[1:]]
    return jobs


def check_command_line(argv: list[str], config_dir: Path, run_directory: bool = True
                       ) -> tuple[str | None, str | None]:
    """Check ``train.py``'s overrides (and ``-m``) before Hydra runs.  Returns ``(error, run_dir)``: the one-line
    refusal (or None), and the run directory Hydra will use (None for a sweep, or where it cannot be known here).
    ``run_directory=False``: the composition only, for a command that prints and runs nothing (``--cfg job``)."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf, open_dict
    from omegaconf.errors import OmegaConfBaseException

    multirun = any(a in ("-m", "--multirun") for a in argv)
    overrides = [a for a in argv if a not in ("-m", "--multirun")]
    register_configs()
    run_dir = resume = None
    try:
        jobs = _jobs(overrides, multirun)
    except HydraException as error:
        return explain(error, config_dir), None
    for job in jobs:
        try:
            with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
                cfg = compose("config", overrides=job, return_hydra_config=True)
            with open_dict(cfg):
                hydra = cfg.pop("hydra")
            if cfg.resume is None:  # a resumed run is checked against its checkpoint, read once, in the job
                quiet = logging.getLogger("fuzzytorch")
                quiet.disabled = True  # its warnings come once, from the job
                try:
                    to_config(cfg)
                finally:
                    quiet.disabled = False
            resume = cfg.resume
        except (HydraException, OmegaConfBaseException) as error:
            return explain(error, config_dir), None
        except ValueError as error:
            return f"invalid configuration: {error}", None
        if not multirun and run_directory:
            try:
                run_dir = str(OmegaConf.select(hydra, "run.dir"))
            except OmegaConfBaseException:  # interpolations only Hydra's job resolves
                run_dir = None
    if run_dir is not None:
        try:
            check_run_directory(run_dir, resume)
        except RunRefused as error:
            return f"refused: {error}", None
    return None, run_dir


def record_run(cfg: Config, out: Path) -> None:
    """Write the run's record into its directory, now held: ``.hydra/config.yaml`` (the configuration that runs),
    ``.hydra/overrides.yaml`` and ``.hydra/hydra.yaml``, and ``train.log``: what the job logged so far, and from
    here on."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    record = out / ".hydra"
    record.mkdir(exist_ok=True)
    hydra = HydraConfig.get()
    write_text(record / "config.yaml", OmegaConf.to_yaml(OmegaConf.create(dataclasses.asdict(cfg))))
    write_text(record / "overrides.yaml", OmegaConf.to_yaml(OmegaConf.create(list(hydra.overrides.task))))
    write_text(record / "hydra.yaml", OmegaConf.to_yaml(OmegaConf.create({"hydra": hydra})))
    root = logging.getLogger()
    handler = logging.FileHandler(out / f"{hydra.job.name}.log")
    handler.setFormatter(next((h.formatter for h in root.handlers if h.formatter is not None), None))
    root.addHandler(handler)
    for early in [h for h in root.handlers if isinstance(h, logging.handlers.MemoryHandler)]:
        early.setTarget(handler)  # what the job logged before it held the directory
        early.flush()
        root.removeHandler(early)


def _remove_if_empty(out: Path) -> None:
    """Remove the directory Hydra created for a refused run if it is empty, and its empty parents below the working
    directory (``outputs/<date>/``)."""
    if _checked.get("run_dir") is None or _checked.get("existed", True):
        return
    if Path(_checked["run_dir"]).resolve() != out.resolve():
        return
    top, path = Path.cwd().resolve(), out.resolve()
    try:
        path.rmdir()
    except OSError:
        return
    path = path.parent
    while top in path.parents:
        try:
            path.rmdir()
        except OSError:
            return
        path = path.parent


def job(cfg: Any) -> None:
    """Hydra's task: run the job in Hydra's run directory and exit with its code."""
    from hydra.core.hydra_config import HydraConfig

    from fuzzytorch.training.run import run_command

    out = Path(HydraConfig.get().runtime.output_dir)
    early = logging.handlers.MemoryHandler(capacity=1 << 16, flushLevel=logging.CRITICAL + 1)
    logging.getLogger().addHandler(early)  # kept for train.log until the run holds its directory; dropped if refused
    try:
        code = run_command(cfg, out, on_start=record_run)
    finally:
        logging.getLogger().removeHandler(early)
    if code == 2:
        _remove_if_empty(out)
    if code:
        sys.exit(code)


def hydra_flags(argv: list[str]) -> tuple[str, list[str]]:
    """What ``train.py``'s arguments ask of Hydra: ``("run", argv)`` for a run or a sweep (``-m``), ``("print",
    overrides)`` for a flag that prints and runs nothing (``--help``, ``--hydra-help``, ``--cfg job``,
    ``--info``), ``("hydra", [])`` for one whose configuration or meaning only Hydra knows
    (``--config-name``, ``--config-path``, ``--config-dir``, ``--shell-completion``, ``--experimental-rerun``).
    Parsed by Hydra's own argument parser (a bad flag: its usage message and exit code 2; ``--version`` prints
    Hydra's version and exits there).

    Raises:
        ValueError: two of Hydra's modes at once (``-m --cfg job``)."""
    from hydra._internal.utils import get_args_parser

    args = get_args_parser().parse_args(argv)
    modes = [flag for flag, on in (("--run", args.run), ("--multirun", args.multirun), ("--cfg", args.cfg),
                                   ("--info", args.info), ("--shell-completion", args.shell_completion)) if on]
    if len(modes) > 1:  # Hydra's answer is a traceback
        raise ValueError(f"only one of --run, --multirun (-m), --cfg, --info and --shell-completion at a time, got "
                         f"{' and '.join(modes)}")
    if args.config_path or args.config_name or args.config_dir or args.shell_completion or args.experimental_rerun:
        return "hydra", []
    overrides = [*(["-m"] if args.multirun else []), *args.overrides]
    return ("print" if args.help or args.hydra_help or args.cfg or args.info else "run"), overrides


def main(config_dir: str | Path) -> None:
    """``python train.py [flags] [overrides]``: check the command line (one line and exit 2 for a bad one; for a
    flag of Hydra's that only prints, the overrides' composition), then let Hydra run :func:`job` (or answer its
    flag) with the configuration in ``config_dir``."""
    import hydra

    config_dir = Path(config_dir).resolve()
    argv = sys.argv[1:]
    try:
        kind, overrides = hydra_flags(argv)
    except ValueError as error:
        print(f"train.py: {error}", file=sys.stderr)
        sys.exit(2)
    if kind != "hydra":
        error, run_dir = check_command_line(overrides, config_dir, run_directory=kind == "run")
        if error is not None:
            print(f"train.py: {error}", file=sys.stderr)
            sys.exit(2)
        if run_dir is not None:
            _checked.update(run_dir=run_dir, existed=Path(run_dir).exists())
            if not any(a.startswith("hydra.run.dir=") for a in argv):  # the directory checked is the one used
                from fuzzytorch.training.run import hydra_value

                sys.argv.append(f"hydra.run.dir={hydra_value(run_dir)}")
    register_configs()
    hydra.main(version_base="1.3", config_path=str(config_dir), config_name="config")(job)()
