"""The engine: up to ``chunk`` ticks of every learner per call, for whatever agents it is given.

It knows the :class:`~fuzzytorch.training.tick.Tick` and the agent protocol, never an agent: every method and any
agent a user writes run through the same code.  Two ways, the same functions:

- **eager**: a Python loop over the tick (``train.compile=false``, and when a compile fails).
- **compiled** (the default, whatever the budget): the tick inside ``torch.while_loop``, compiled by
  ``torch.compile(fullgraph=True, dynamic=False)`` into one call of up to ``chunk`` ticks.  A loop and not ``chunk``
  unrolled ticks, because inductor's code generation is superlinear in graph size.  The loop carries the
  :class:`TickState` packed into one ``(rows, lanes)`` tensor per dtype with the learners *last* (a compiled loop
  pays for every tensor it carries, and with the learners innermost its loops vectorise); inside, every leaf is a
  ``(lanes, …)`` view again, so agents see their usual shapes.  The large leaves (:data:`APART` values or more per
  learner: a Q table, a network's weights and traces) are not carried but updated in place where they lie, so a
  tick writes only what it changes.

**Batch invariance.**  The compiled code runs on :func:`padded_lanes` ``(L)`` lanes, whole blocks of :data:`LANES`
(16): the learners, then inactive copies of learner 0 whose results are dropped.  Every learner lane then goes
through the same full-width vector code (no scalar code for one learner, no masked tail), nothing mixes lanes
(every random number is keyed by the learner's own counters), so learner ``k`` of any batch is bit for bit the
compiled single run of seed ``seed + k`` (``tests/test_engine.py``; checked too for Dai, Q(λ), FACL, and FACL on
Pendulum, at 17 learners, 32 lanes, against their single runs, 16 lanes).  The eager engine plays the same
trajectories to float rounding only: torch's eager kernels and inductor's code round differently.

The chunk stops early once no learner is left active (a lone learner's call ends with its episode).  A learner
whose episode ended, or whose TD error went non-finite, sits still until the chunk ends; the trainer then ends its
episode as after a single tick.

**Compile once.**  Engines of one process with the same ``share`` key (the trainer's: the configuration without the
seed, the learner count and the budget) and the same lanes call one compiled chunk: a batch and its single runs, a
paused run and its resume, a sweep over seeds compile once.  Across processes the chunk is compiled ahead of time:
``torch.export`` and AOTInductor make a package of it, kept in a private cache directory and loaded by the next
process of the same key in a few hundredths of a second, with no tracing (:mod:`~fuzzytorch.training.compile_cache`:
where, the key, a bad package; ``FUZZYTORCH_COMPILE_CACHE=off`` keeps nothing).  Cached or not, every compiled chunk
is such a package, so a warm start plays the fresh compile's numbers bit for bit.  Where the export fails (an agent
that calls ``torch.func`` inside the tick) the chunk is compiled by ``torch.compile`` instead (a warning), whose
graph torch's FX graph cache keeps (``while_loop`` marked cacheable, :func:`_cacheable_while_loop`): a second
process skips inductor's code generation, not dynamo's tracing.  ``FUZZYTORCH_AOT=off`` asks for that way.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import time
import types
from collections.abc import Callable, Hashable, Iterator
from dataclasses import dataclass

import torch
from torch import Tensor
from torch.utils._pytree import tree_flatten, tree_unflatten

from fuzzytorch.training import compile_cache
from fuzzytorch.training.tick import Tick, TickResult, TickState

log = logging.getLogger("fuzzytorch")

# Inductor options, measured on 2 CPU cores: the C++ wrapper calls the loop body for a fraction of what the Python
# one pays (one learner: ~40 against ~110 µs a tick); realizing shared intermediates early (instead of inlining
# them into every consumer) roughly halves the compile time at 1024 learners.
COMPILE_OPTIONS = {"cpp_wrapper": True, "realize_opcount_threshold": 4, "realize_reads_threshold": 2}
# The same for AOTInductor (whose wrapper is C++ always).
AOT_OPTIONS = {key: value for key, value in COMPILE_OPTIONS.items() if key != "cpp_wrapper"}
AOT_ENV = compile_cache.AOT_ENV  # FUZZYTORCH_AOT=off: torch.compile in every process instead


# The compiled code runs on a multiple of LANES learner lanes (padded with inactive copies): with the learners the
# innermost, vectorised dim, every lane then goes through the same full-width vector code, with no scalar or
# masked tail (x86 vectors hold 2-16 floats), so a learner's bits do not depend on how many share its batch.
LANES = 16


# A leaf of the training state with at least APART values per learner (a Q table, a network's weights and traces)
# is not carried by the compiled loop but updated in place (Engine._chunk): a carried leaf is written whole into a
# new carry every tick, and a table updated at a few cells was copied twice a tick.  Measured at 1024 learners, one
# thread (docs/performance.md): qlearning 3.5x and dai 3.1x faster, qlfis unchanged; keeping every leaf apart was
# slower (more tensors for each tick to pass, and none of the small ones gains).
APART = 16


def padded_lanes(learners: int) -> int:
    """The lanes the compiled engine runs ``learners`` on: the next multiple of :data:`LANES`."""
    return -(-learners // LANES) * LANES


# ---------------------------------------------------------------------------------------------- packing
@dataclass(frozen=True)
class _Leaf:
    group: int  # which packed tensor (-1: kept apart, updated in place)
    offset: int  # first row
    shape: tuple[int, ...]  # (L, *shape)
    is_bool: bool


class Packer:
    """A pytree of ``(L, …)`` tensors <-> one ``(rows, L)`` tensor per storage dtype, learners last.

    Floating leaves are grouped by dtype; integer and bool leaves share one int64 tensor.  Unpacking gives views.
    With ``apart``, a leaf of at least ``apart`` values per learner is not packed: :meth:`pack` leaves it out and
    :meth:`unpack` takes it, as it is, from ``apart``'s list (in the order of the tree).
    """

    def __init__(self, example: object, learners: int, apart: int | None = None) -> None:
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
            if apart is not None and math.prod(leaf.shape[1:]) >= apart:
                self.leaves.append(_Leaf(-1, 0, tuple(leaf.shape), False))
                continue
            storage = leaf.dtype if leaf.is_floating_point() else torch.int64
            if storage not in self.dtypes:
                self.dtypes.append(storage)
                rows.append(0)
            group = self.dtypes.index(storage)
            self.leaves.append(_Leaf(group, rows[group], tuple(leaf.shape), leaf.dtype == torch.bool))
            rows[group] += math.prod(leaf.shape[1:])
        self.rows = rows

    def pack(self, tree: object) -> tuple[Tensor, ...]:
        leaves, spec = tree_flatten(tree)
        if spec != self.spec:  # (at trace time: free) a tick must return its state's structure, in its order
            raise ValueError(f"the tick returned a state of another structure than it was given: {spec} "
                             f"against {self.spec}")
        parts: list[list[Tensor]] = [[] for _ in self.dtypes]
        for leaf, spec in zip(leaves, self.leaves, strict=True):
            if spec.group < 0:
                continue
            parts[spec.group].append(leaf.reshape(self.learners, -1).to(self.dtypes[spec.group]).t())
        return tuple(torch.cat(p) for p in parts)

    def apart(self, leaves: list[Tensor]) -> list[Tensor]:
        """The leaves (of a flattened tree of this structure) that are kept apart, in order."""
        return [leaf for leaf, spec in zip(leaves, self.leaves, strict=True) if spec.group < 0]

    def unpack(self, packed: tuple[Tensor, ...], apart: list[Tensor] | None = None) -> object:
        leaves = []
        rest = iter(apart or ())
        for spec in self.leaves:
            if spec.group < 0:
                leaves.append(next(rest))
                continue
            block = packed[spec.group][spec.offset:spec.offset + math.prod(spec.shape[1:])]
            leaf = block.t().view(spec.shape)
            leaves.append(leaf != 0 if spec.is_bool else leaf)
        return tree_unflatten(leaves, self.spec)


# ---------------------------------------------------------------------------------------------- the engine
_ENGINES = itertools.count()
_SHARED: dict[Hashable, Callable[..., Tensor]] = {}  # share key -> the chunk function the first engine compiled
MAX_SHARED = 32  # compiled chunks a process keeps for later engines (the oldest goes first)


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
        tick: the pure tick (game and agents) of ``learners`` learners.
        learners: ``L``.
        chunk: ticks per call at most.
        compile: compiled (default) or eager chunks.
        lanes_tick: a function ``lanes -> Tick``, the same tick for ``lanes`` learners (its agents built for that
            many).  Given, the compiled chunks run on :func:`padded_lanes` ``(L)`` lanes, so that learner ``k``'s
            numbers do not depend on ``L``; without it, on ``L`` lanes.
        share: a key that says what the tick computes besides its state (game, method, settings; not the seed nor
            the learner count).  Engines of one process with equal keys and lanes share one compiled chunk: the
            first compiles it, the others call it (a sweep, a resumed run, a batch and its single runs).

    Attributes:
        compiled: whether chunks run compiled (after a failed compile: ``False``).
        lanes: the learner lanes of the compiled code (``L`` and its inactive padding).
        compile_seconds: the wall time of the first compiled call (tracing and compiling), once made; 0 eager.
        retried: whether the compile with the large leaves updated in place failed, so that every leaf is carried
            (torch 2.13 cannot trace a ``torch.func`` transform in such a loop).

    Examples::

        engine = Engine(trainer.tick_function, trainer.L, chunk=64)
        result = engine.run(trainer.tick_state(), trainer.running)  # up to 64 ticks, written in place
    """

    def __init__(self, tick: Tick, learners: int, chunk: int = 64, compile: bool = True,
                 lanes_tick: Callable[[int], Tick] | None = None, share: Hashable | None = None) -> None:
        self.tick = tick
        self.learners = learners
        self.chunk = chunk
        self.compiled = bool(compile)
        self.lanes = padded_lanes(learners) if lanes_tick is not None else learners
        units = tuple(roles for roles, _ in getattr(tick, "units", ()))  # which roles one call serves (stacked)
        self.share = None if share is None else (share, chunk, self.lanes, units)
        self._lanes_tick = tick if self.lanes == learners else None
        self._make_lanes_tick = lanes_tick
        self.compile_seconds = 0.0
        self._package_failed = False  # a package's call raised: this engine compiles just in time
        self._packer: Packer | None = None
        self._function: Callable[..., tuple] | None = None
        self.retried = False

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
        unpacking happen inside the graph, where they cost next to nothing.  The large leaves (:data:`APART`) are
        not carried: the body reads them where they lie and writes their new values into them (``torch.while_loop``
        lets its body mutate tensors it does not carry, under ``no_grad``), so inductor computes an update of a few
        entries (``index_put``) in place, and everything else straight into the leaf, instead of into a new
        carry.
        """
        packer, chunk, tick = self._packer, self.chunk, self._lanes_tick

        def cond(k: Tensor, flags: Tensor, *carry: Tensor) -> Tensor:
            return (k < chunk) & (running & (flags[0] == 0) & (flags[2] == 0)).any()

        apart = packer.apart(list(leaves))

        def body(k: Tensor, flags: Tensor, *carry: Tensor) -> tuple[Tensor, ...]:
            result = tick(packer.unpack(carry, apart), running & (flags[0] == 0) & (flags[2] == 0))
            new = torch.stack([result.ended, result.captured, result.bad]).to(flags.dtype)
            for leaf, value in zip(apart, packer.apart(tree_flatten(result.state)[0]), strict=True):
                leaf.copy_(value)
            return (k + 1, flags | new, *packer.pack(result.state))

        k = torch.zeros((), dtype=torch.int64, device=running.device)
        flags = torch.zeros(3, running.shape[0], dtype=torch.int64, device=running.device)
        packed = packer.pack(tree_unflatten(list(leaves), packer.spec))
        out = torch.while_loop(cond, body, (k, flags, *packed))
        for leaf, value in zip(leaves, tree_flatten(packer.unpack(out[2:], apart))[0], strict=True):
            if value is not leaf:
                leaf.copy_(value)
        return out[1]

    def _compile(self, args: tuple, started: float | None = None) -> Tensor | None:
        function = _SHARED.get(self.share)
        start = time.perf_counter() if started is None else started
        if function is None:
            log.info("engine: compiling %d ticks per call for %d learners (about 10-30 s the first time, under a "
                     "second when this shape is in the compile cache; %d lanes)", self.chunk, self.learners,
                     self.lanes)
            if self._lanes_tick is None:
                self._lanes_tick = self._make_lanes_tick(self.lanes)
            function = None if self._package_failed else self._ahead_of_time(args)
            if function is None:
                function = self._just_in_time()
        else:  # this process compiled (or loaded) it already
            log.info("engine: %d learners on the %d-lane chunk this process compiled already", self.learners,
                     self.lanes)
        # (torch.compile's graph cache needs the loop marked cacheable; a loaded package needs nothing, not even
        # inductor's import)
        tracing = _cacheable_while_loop() if getattr(function, "loader", None) is None else contextlib.nullcontext()
        # the leaves the loop writes in place, as they were: a call that fails after some ticks (an error raised by
        # the compiled code, not by the compile) leaves none of them half-written for the retry or the eager ticks
        apart = self._packer.apart(list(args[1:]))
        saved = [leaf.clone() for leaf in apart]
        try:
            with tracing:
                out = function(*args)
        except Exception as error:  # no C++ compiler, an op inductor cannot lower, …: the same ticks, eagerly
            for leaf, old in zip(apart, saved, strict=True):
                leaf.copy_(old)
            if getattr(function, "loader", None) is not None:  # a package that loads but cannot run: never again
                log.warning("engine: the compiled package failed when called (%s: %s); compiling just in time",
                            type(error).__name__, error)
                compile_cache.forget(function)
                self._package_failed = True
                return self._compile(args, start)
            if apart:
                # torch 2.13 cannot trace a torch.func transform (a user's agent taking gradients by torch.func)
                # in a loop body that writes in place: the same loop with every leaf carried
                log.info("engine: the compile with the large leaves updated in place failed (%s); compiling with "
                         "every leaf carried", type(error).__name__)
                self._packer = Packer(tree_unflatten(list(args[1:]), self._packer.spec), self.lanes)
                self.retried = True
                return self._compile(args, start)
            log.warning("engine: torch.compile failed (%s: %s); running the ticks eagerly", type(error).__name__,
                        error)
            self.compiled = False
            return None
        self.compile_seconds = time.perf_counter() - start
        self._function = function
        if self.share is not None and self.share not in _SHARED:
            while len(_SHARED) >= MAX_SHARED:
                del _SHARED[next(iter(_SHARED))]
            _SHARED[self.share] = function
        log.info("engine: compiled in %.1f s", self.compile_seconds)
        return out

    def _ahead_of_time(self, args: tuple) -> Callable[..., Tensor] | None:
        """The chunk exported and compiled by AOTInductor, or loaded from the compile cache
        (:func:`~fuzzytorch.training.compile_cache.ahead_of_time`); None where that fails (then
        :meth:`_just_in_time`)."""
        tick = self._lanes_tick
        return compile_cache.ahead_of_time(self._chunk, args, self.share, [tick.game, *tick.agents.values()],
                                           AOT_OPTIONS)

    def _just_in_time(self) -> Callable[..., Tensor]:
        """The chunk under ``torch.compile`` (dynamo traces it in every process; inductor's code is cached)."""
        # (Turning vectorisation off for one learner would compile and tick ~20 % faster, but inductor 2.13 then
        # builds later vectorised graphs of the same process against the wrong headers: left on.)
        return torch.compile(_own_code(self._chunk), fullgraph=True, dynamic=False, options=COMPILE_OPTIONS)

    @torch.no_grad()
    def run(self, s: TickState, running: Tensor) -> TickResult:
        """Up to ``chunk`` ticks of the learners in ``running``, written into the tensors of ``s`` in place.

        Returns ``s`` (updated) with the chunk's masks.
        """
        if self.compiled:
            leaves, spec = tree_flatten(s)
            lanes, pad = self._lanes_in(leaves, running)
            if self._packer is None:
                self._packer = Packer(tree_unflatten(lanes[1:], spec), self.lanes, APART)
            elif spec != self._packer.spec:
                raise ValueError("the training state changed structure between chunks (an agent's state gained or "
                                 "lost an entry)")
            flags = self._function(*lanes) if self._function is not None else self._compile(lanes)
            for leaf, lane in zip(leaves, lanes[1:], strict=True):
                if lane is not leaf:
                    leaf.copy_(lane[:self.learners] if pad else lane)
            if flags is not None:
                ended, captured, bad = (flags[:, :self.learners] != 0).unbind(0)
                return TickResult(s, ended, captured, bad)
        result = self._run_eager(s, running)  # (also after a failed compile)
        write_into(s, result.state)
        return TickResult(s, result.ended, result.captured, result.bad)

    def _lanes_in(self, leaves: list[Tensor], running: Tensor) -> tuple[list[Tensor], int]:
        """``[running, *leaves]`` on the compiled code's :attr:`lanes`: the learners, then ``pad`` inactive copies
        of learner 0 (finite values that never move and whose results are dropped).

        Without padding, a tensor of unusual strides (a view, or a size-1 dim with a stride of 2) is passed as a
        standard copy and written back, rather than compiled for again (the compiled code is specialised on
        strides), and so is a tensor that shares memory with an earlier one."""
        pad = self.lanes - self.learners
        if pad:
            padded = [torch.cat([x, x[:1].expand(pad, *x.shape[1:])]) for x in leaves]
            return [torch.cat([running, running.new_zeros(pad)]), *padded], pad
        # the compiled loop writes the large leaves in place: two leaves sharing memory are passed as copies too
        seen: set[int] = set()
        lanes = [running]
        for leaf in leaves:
            storage = leaf.untyped_storage().data_ptr()
            shared = storage in seen and leaf.numel() > 0
            seen.add(storage)
            lanes.append(leaf if leaf.stride() == _standard_strides(leaf.shape) and not shared else
                         leaf.clone(memory_format=torch.contiguous_format))
        return lanes, 0


def on_lanes(lanes: int, learners: int, function: Callable[..., object], *args: object) -> object:
    """``function(*args)`` computed on ``lanes`` learner lanes, its ``(learners, …)`` results cut back.

    Every tensor of ``args`` whose first dim is ``learners`` gets ``lanes − learners`` copies of learner 0 appended
    (as the compiled chunks do); every tensor of the result with ``lanes`` rows is cut to the first ``learners``.
    What the trainer computes eagerly between chunks (a game's reset, an agent's episode start: a schedule's
    ``pow``, a start's ``cos``) then runs through the same vector code for any batch: torch's eager CPU kernels
    take a scalar path for a one-element tensor and for the tail of a longer one, whose last bit may differ.
    """
    if lanes == learners:
        return function(*args)
    leaves, spec = tree_flatten(args)
    padded = [torch.cat([x, x[:1].expand(lanes - learners, *x.shape[1:])])
              if isinstance(x, Tensor) and x.dim() > 0 and x.shape[0] == learners else x for x in leaves]
    out, out_spec = tree_flatten(function(*tree_unflatten(padded, spec)))
    return tree_unflatten([x[:learners] if isinstance(x, Tensor) and x.dim() > 0 and x.shape[0] == lanes else x
                           for x in out], out_spec)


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
