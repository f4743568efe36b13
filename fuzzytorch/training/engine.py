"""The engine: up to ``chunk`` ticks of every learner per call, for whatever agents it is given.

It knows the :class:`~fuzzytorch.training.tick.Tick` and the agent protocol, never an agent: every method and any
agent a user writes run through the same code.  Two ways, the same functions:

- **eager**: a Python loop over the tick (``train.compile=false``, and short runs).
- **compiled**: the tick inside ``torch.while_loop``, compiled by ``torch.compile(fullgraph=True, dynamic=False)``
  into one call of up to ``chunk`` ticks.  A loop and not ``chunk`` unrolled ticks, because inductor's code
  generation is superlinear in graph size.  The loop carries the whole :class:`TickState` packed into one
  ``(rows, L)`` tensor per dtype with the learners *last* (a compiled loop pays for every tensor it carries, and
  with the learners innermost its loops vectorise); inside, every leaf is a ``(L, …)`` view again, so agents see
  their usual shapes.

The chunk stops early once no learner is left active (a lone learner's call ends with its episode).  A learner
whose episode ended, or whose TD error went non-finite, sits still until the chunk ends; the trainer then ends its
episode as after a single tick.  Because every random number is keyed by the learner's own counters, both ways
play the same trajectories, to float rounding (``tests/test_engine.py``).

Compiling pays when the work is large: the decision (``compile=None``) compares the eager time the run's budget of
learner-ticks would take with the time a compile takes, and is logged.  The compiled graph is cached on disk
across processes (torch's FX graph cache, with ``while_loop`` marked cacheable: the loop's body is part of the
key, see :func:`_cacheable_while_loop`), so a second run of the same shape skips inductor's code generation.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import time
import types
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import torch
from torch import Tensor
from torch.utils._pytree import tree_flatten, tree_unflatten

from fuzzytorch.training.tick import Tick, TickResult, TickState

log = logging.getLogger("fuzzytorch")

# Inductor options, measured on 2 CPU cores: the C++ wrapper calls the loop body for a fraction of what the Python
# one pays (one learner: ~40 against ~110 µs a tick); realizing shared intermediates early (instead of inlining
# them into every consumer) roughly halves the compile time at 1024 learners.
COMPILE_OPTIONS = {"cpp_wrapper": True, "realize_opcount_threshold": 4, "realize_reads_threshold": 2}


# The cost model of the automatic compile decision (seconds, measured on 2 CPU cores with torch 2.13): an eager
# tick costs about EAGER_TICK_S plus EAGER_LEARNER_STEP_S per learner; a compile about COMPILE_S (less when cached).
EAGER_TICK_S = 2e-3
EAGER_LEARNER_STEP_S = 3e-6
COMPILE_S = 20.0


def should_compile(learners: int, ticks: int) -> tuple[bool, float]:
    """Whether ``ticks`` ticks of ``learners`` learners repay a compile, and the eager time they would take."""
    eager = ticks * (EAGER_TICK_S + EAGER_LEARNER_STEP_S * learners)
    return eager > COMPILE_S, eager


# ---------------------------------------------------------------------------------------------- packing
@dataclass(frozen=True)
class _Leaf:
    group: int  # which packed tensor
    offset: int  # first row
    shape: tuple[int, ...]  # (L, *shape)
    is_bool: bool


class Packer:
    """A pytree of ``(L, …)`` tensors <-> one ``(rows, L)`` tensor per storage dtype, learners last.

    Floating leaves are grouped by dtype; integer and bool leaves share one int64 tensor.  Unpacking gives views.
    """

    def __init__(self, example: object, learners: int) -> None:
        leaves, self.spec = tree_flatten(example)
        self.learners = learners
        self.dtypes: list[torch.dtype] = []
        rows: list[int] = []
        self.leaves: list[_Leaf] = []
        for i, leaf in enumerate(leaves):
            if not isinstance(leaf, Tensor) or leaf.dim() == 0 or leaf.shape[0] != learners:
                shape = tuple(leaf.shape) if isinstance(leaf, Tensor) else type(leaf).__name__
                raise ValueError(f"every tensor of the training state must have the learner dim first, "
                                 f"(L={learners}, …); leaf {i} has shape {shape}")
            storage = leaf.dtype if leaf.is_floating_point() else torch.int64
            if storage not in self.dtypes:
                self.dtypes.append(storage)
                rows.append(0)
            group = self.dtypes.index(storage)
            self.leaves.append(_Leaf(group, rows[group], tuple(leaf.shape), leaf.dtype == torch.bool))
            rows[group] += math.prod(leaf.shape[1:])
        self.rows = rows

    def pack(self, tree: object) -> tuple[Tensor, ...]:
        leaves = tree_flatten(tree)[0]
        parts: list[list[Tensor]] = [[] for _ in self.dtypes]
        for leaf, spec in zip(leaves, self.leaves, strict=True):
            parts[spec.group].append(leaf.reshape(self.learners, -1).to(self.dtypes[spec.group]).t())
        return tuple(torch.cat(p) for p in parts)

    def unpack(self, packed: tuple[Tensor, ...]) -> object:
        leaves = []
        for spec in self.leaves:
            block = packed[spec.group][spec.offset:spec.offset + math.prod(spec.shape[1:])]
            leaf = block.t().view(spec.shape)
            leaves.append(leaf != 0 if spec.is_bool else leaf)
        return tree_unflatten(leaves, self.spec)


# ---------------------------------------------------------------------------------------------- the engine
_ENGINES = itertools.count()


def _own_code(function: Callable[..., tuple]) -> Callable[..., tuple]:
    """``function`` behind a code object of its own.

    Dynamo keeps the compiled variants of a function on its code object and gives up (a hard error under
    ``fullgraph=True``) after ``torch._dynamo.config.recompile_limit`` (8) of them; every engine compiles its own
    shapes, so a process that builds many trainers (a benchmark, a notebook, a sweep in process) would otherwise
    stop compiling.
    """

    def chunk(*args: object) -> tuple:
        return function(*args)

    code = chunk.__code__.replace(co_name=f"engine_chunk_{next(_ENGINES)}")
    return types.FunctionType(code, chunk.__globals__, code.co_name, None, chunk.__closure__)


@contextlib.contextmanager
def _cacheable_while_loop() -> Iterator[None]:
    """Let torch's FX graph cache store graphs that contain ``while_loop``.

    torch 2.13 skips every graph with a higher-order op unless the op is marked cacheable; for ``while_loop`` it is
    safe because the cache key is computed from the whole graph module, the loop's cond and body subgraphs
    included (``tests/test_engine.py`` checks that a changed constant inside the body misses the cache).
    """
    import torch._inductor.config as inductor_config

    marked = dict(inductor_config.unsafe_marked_cacheable_functions)
    marked["torch.ops.higher_order.while_loop"] = torch.__version__
    with inductor_config.patch(unsafe_marked_cacheable_functions=marked):
        yield


class Engine:
    """Plays up to ``chunk`` ticks of every learner per :meth:`run`; see the module docstring.

    Args:
        tick: the pure tick (game and agents).
        learners: ``L``.
        chunk: ticks per call at most.
        compile: ``True``, ``False``, or ``None`` to decide by the work (``work_ticks``).
        work_ticks: the run's budget in ticks (episodes × the longest episode), for ``compile=None``.

    Attributes:
        compiled: whether chunks run compiled (after a failed compile: ``False``).
        compile_seconds: the wall time of the first compiled call (tracing and compiling), once made; 0 eager.
    """

    def __init__(self, tick: Tick, learners: int, chunk: int = 64, compile: bool | None = None,
                 work_ticks: int | None = None) -> None:
        self.tick = tick
        self.learners = learners
        self.chunk = chunk
        if compile is None:
            ticks = work_ticks if work_ticks is not None else 0
            compile, eager = should_compile(learners, ticks)
            log.info("engine: %d learners × up to %d ticks would take ~%.0f s eagerly against ~%.0f s to compile: "
                     "%s (train.compile=%s forces it)", learners, ticks, eager, COMPILE_S,
                     "compiling" if compile else "running eagerly", "false" if compile else "true")
        self.compiled = bool(compile)
        self.compile_seconds = 0.0
        self._packer: Packer | None = None
        self._function: Callable[..., tuple] | None = None

    # ------------------------------------------------------------------ eager
    def _run_eager(self, s: TickState, running: Tensor) -> TickResult:
        ended = torch.zeros_like(running)
        captured, bad = ended.clone(), ended.clone()
        for _ in range(self.chunk):
            active = running & ~ended & ~bad
            if not bool(active.any()):
                break
            result = self.tick(s, active)
            s = result.state
            ended, captured, bad = ended | result.ended, captured | result.captured, bad | result.bad
        return TickResult(s, ended, captured, bad)

    # ------------------------------------------------------------------ compiled
    def _chunk(self, running: Tensor, *leaves: Tensor) -> Tensor:
        """The compiled function: ``while_loop`` over the tick on the packed state, written back into ``leaves``
        (the flattened :class:`TickState`) in place; returns the ``(3, L)`` ended / captured / bad flags.

        The flags are carried apart from the state so that the loop's condition reads only them; packing and
        unpacking happen inside the graph, where they cost next to nothing.
        """
        packer, chunk, tick = self._packer, self.chunk, self.tick

        def cond(k: Tensor, flags: Tensor, *carry: Tensor) -> Tensor:
            return (k < chunk) & (running & (flags[0] == 0) & (flags[2] == 0)).any()

        def body(k: Tensor, flags: Tensor, *carry: Tensor) -> tuple[Tensor, ...]:
            result = tick(packer.unpack(carry), running & (flags[0] == 0) & (flags[2] == 0))
            new = torch.stack([result.ended, result.captured, result.bad]).to(flags.dtype)
            return (k + 1, flags | new, *packer.pack(result.state))

        k = torch.zeros((), dtype=torch.int64, device=running.device)
        flags = torch.zeros(3, running.shape[0], dtype=torch.int64, device=running.device)
        packed = packer.pack(tree_unflatten(list(leaves), packer.spec))
        out = torch.while_loop(cond, body, (k, flags, *packed))
        for leaf, value in zip(leaves, tree_flatten(packer.unpack(out[2:]))[0], strict=True):
            leaf.copy_(value)
        return out[1]

    def _compile(self, args: tuple) -> Tensor | None:
        log.info("engine: compiling %d ticks per call for %d learners (about 10-30 s the first time, a few seconds "
                 "when this shape is in torch's compile cache)", self.chunk, self.learners)
        start = time.perf_counter()
        # (Turning vectorisation off for one learner would compile and tick ~20 % faster, but inductor 2.13 then
        # builds later vectorised graphs of the same process against the wrong headers: left on.)
        compiled = torch.compile(_own_code(self._chunk), fullgraph=True, dynamic=False, options=COMPILE_OPTIONS)
        try:
            with _cacheable_while_loop():
                out = compiled(*args)
        except Exception as error:  # no C++ compiler, an op inductor cannot lower, …: the same ticks, eagerly
            log.warning("engine: torch.compile failed (%s: %s); running the ticks eagerly", type(error).__name__,
                        error)
            self.compiled = False
            return None
        self.compile_seconds = time.perf_counter() - start
        self._function = compiled
        log.info("engine: compiled in %.1f s", self.compile_seconds)
        return out

    @torch.no_grad()
    def run(self, s: TickState, running: Tensor) -> TickResult:
        """Up to ``chunk`` ticks of the learners in ``running``, written into the tensors of ``s`` in place.

        Returns ``s`` (updated) with the chunk's masks.
        """
        if self.compiled:
            leaves, spec = tree_flatten(s)
            if self._packer is None:
                self._packer = Packer(s, self.learners)
            elif spec != self._packer.spec:
                raise ValueError("the training state changed structure between chunks (an agent's state gained or "
                                 "lost an entry)")
            # The compiled code is specialised on strides: a tensor with unusual ones (a view, or a size-1 dim with
            # a stride of 2) is passed as a standard copy and written back, rather than compiled for again.
            unusual = [(i, leaf) for i, leaf in enumerate(leaves) if leaf.stride() != _standard_strides(leaf.shape)]
            for i, leaf in unusual:
                leaves[i] = leaf.clone(memory_format=torch.contiguous_format)
            args = (running, *leaves)
            flags = self._function(*args) if self._function is not None else self._compile(args)
            for i, leaf in unusual:
                leaf.copy_(leaves[i])
            if flags is not None:
                ended, captured, bad = (flags != 0).unbind(0)
                return TickResult(s, ended, captured, bad)
        result = self._run_eager(s, running)  # (also after a failed compile)
        write_into(s, result.state)
        return TickResult(s, result.ended, result.captured, result.bad)


def _standard_strides(shape: torch.Size) -> tuple[int, ...]:
    strides, step = [], 1
    for size in reversed(shape):
        strides.append(step)
        step *= max(size, 1)
    return tuple(reversed(strides))


def write_into(target: object, source: object) -> None:
    """Copy every tensor of the pytree ``source`` into the same place of ``target`` (same structure), in place."""
    for old, new in zip(tree_flatten(target)[0], tree_flatten(source)[0], strict=True):
        if old is not new:
            old.copy_(new)
