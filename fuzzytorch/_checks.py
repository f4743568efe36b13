"""Range checks whose messages name the configuration key and its allowed range."""

from __future__ import annotations

import math


def check_range(prefix: str, name: str, value: float, low: float | None, high: float | None,
                low_open: bool = False, high_open: bool = False) -> None:
    """Raise ``ValueError("<prefix>.<name> must be in <range>, got <value>")`` when ``value`` is outside the range
    or not a finite number (an open end of the range is not an allowed value: ``inf`` is refused)."""
    finite = not isinstance(value, float) or math.isfinite(value)
    ok = finite
    if low is not None:
        ok &= value > low if low_open else value >= low
    if high is not None:
        ok &= value < high if high_open else value <= high
    if not ok:
        left = ("(" if low_open else "[") + (_number(low) if low is not None else "-inf")
        right = (_number(high) if high is not None else "inf") + (")" if high_open else "]")
        key = f"{prefix}.{name}" if prefix else name
        raise ValueError(f"{key} must be {'' if finite else 'a finite number '}in {left}, {right}, got {value!r}")


def check_choice(prefix: str, name: str, value: object, choices: tuple) -> None:
    if value not in choices:
        key = f"{prefix}.{name}" if prefix else name
        raise ValueError(f"{key} must be one of {list(choices)}, got {value!r}")


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def check_positive(name: str, value: float) -> float:
    """``value`` as a float; ``ValueError("<name> must be a finite number > 0, got <value>")`` where it is not."""
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value}")
    return value


def check_mirror(method: object, game: str, mirrored: bool) -> None:
    """Refuses (``ValueError``) a mirror-symmetric method (``method.symmetry`` other than none) on a game without a
    mirror symmetry (``mirrored``: whether the game has one), at composition rather than when the agent is built."""
    symmetry = getattr(method, "symmetry", "none")
    if symmetry != "none" and not mirrored:
        raise ValueError(f"method.symmetry={symmetry} needs a game with a mirror symmetry; game={game} has none: "
                         f"use method.symmetry=none")


def check_input_names(method: object, game: str, known: dict[str, tuple[str, ...]]) -> None:
    """Refuses (``ValueError``) ``method.inputs`` or ``method.ranges`` that name an input some learning role lacks
    (``known``: role -> the inputs it may see, :func:`~fuzzytorch.agents.inputs.input_names`), at composition rather
    than when the agent is built."""
    named = list(getattr(method, "inputs", None) or []) + list(getattr(method, "ranges", None) or {})
    for role, names in known.items() if named else ():
        unknown = [name for name in named if name not in names]
        if unknown:
            raise ValueError(f"method.inputs and method.ranges name inputs of {list(names)} ({role} of "
                             f"game={game}), got {unknown}")


def check_set_counts(method: object, game: str, inputs: dict[str, tuple[str, ...]], context: str | None = None
                     ) -> None:
    """Refuses (``ValueError``) ``method.n_mfs`` given as a list whose length is not the number of inputs of every
    learning role (``inputs``: role -> its input names; ``method.inputs``, where set, names them instead); the
    message says where (``context``, else the role and the game)."""
    counts = getattr(method, "n_mfs", None)
    if not isinstance(counts, (list, tuple)):
        return
    for role, names in inputs.items():
        names = list(method.inputs) if getattr(method, "inputs", None) is not None else list(names)
        if len(counts) != len(names):
            raise ValueError(f"method.n_mfs has one count per input: {len(names)} for {names} "
                             f"({context or f'{role} of game={game}'}), got {list(counts)}")
