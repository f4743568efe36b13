"""One package built: the chunk (or the greedy games) exported by ``torch.export`` and compiled by AOTInductor into a
``.pt2`` file, for :mod:`~fuzzytorch.training.compile_cache`, which keys, keeps and loads it.

Measured on the 2-core machine (``python train.py``, empty caches, docs/performance.md "Compile time"), a cold build
is one thread waiting, in turn, on: the export (Python, 3-8 s), inductor's probe of the CPU's vector ISAs (six
small C++ programs compiled and each loaded by a child Python, 6-12 s, once a process), inductor's lowering and code
generation (Python, 2-15 s), then two C++ compiles one after the other (the wrapper at ``-O1``, 6-18 s for the
chunk's 3,300 lines, and the kernels at ``-O3``, 2-8 s) and the link.  Two of these overlap here, on the second core,
with nothing about the commands or the code changed (the same compiler lines, the same objects):

* the ISA probe runs in a thread while the main thread exports (:func:`_probe_while`); its programs are kept in
  a private directory beside the packages (``<cache>/isa``), so a later process of the same machine skips them;
* the wrapper's compile runs in a thread while the kernels' compiles (:func:`_wrapper_beside_kernels`).

And no precompiled headers (:data:`BUILD_OPTIONS`): AOTInductor keeps them in ``/tmp/torchinductor_<user>``,
whatever inductor's cache directory (torch 2.13's ``default_cache_dir``), a directory shared by every process of the
user and created without an owner check, so a header planted there would enter the package; a machine's first
build paid 5-15 s for each of the two headers (the wrapper's and the kernels'), and they saved nothing measurable on
the wrapper's compile (its time is the optimiser's, not the parsing's: 6.1 s without, 6.6 s with, user seconds)
and about 1.5 s on the kernels', which now runs beside the longer wrapper's.  The same code (no option of the
generated code changes; the checkpoints of a run equal the ones built with them tensor for tensor).
"""

from __future__ import annotations

import contextlib
import logging
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import torch
from torch import Tensor

log = logging.getLogger("fuzzytorch")

Output = Tensor | tuple[Tensor, ...]

# inductor options of every build besides the caller's (the key names them through this module's source)
BUILD_OPTIONS = {"aot_inductor.precompile_headers": False}


class _Chunk(torch.nn.Module):
    """``function`` as the module ``torch.export`` wants."""

    def __init__(self, function: Callable[..., Output]) -> None:
        super().__init__()
        self.function = function

    def forward(self, *args: Tensor) -> Output:
        return self.function(*args)


_BUILDING = threading.RLock()  # one build at a time in a process: the wrapper's overlap patches a class's method


def export_and_compile(function: Callable[..., Output], args: Sequence[Tensor], package: Path, options: dict,
                       probes: Path | None = None) -> None:
    """``function`` exported for ``args`` and compiled by AOTInductor with ``options`` into ``package`` (a ``.pt2``
    path in a fresh private directory); ``probes``: a private directory where inductor's ISA probe keeps its
    programs (None: the build's own temporary one).  Builds of several threads run one after the other."""
    with _BUILDING:
        _export_and_compile(function, args, package, options, probes)


def _export_and_compile(function: Callable[..., Output], args: Sequence[Tensor], package: Path, options: dict,
                        probes: Path | None) -> None:
    import torch._inductor
    from torch._inductor.runtime.cache_dir_utils import temporary_cache_dir

    start = time.perf_counter()
    # export and compile on copies: the chunk writes into its inputs, and this is not yet a call of it
    example = tuple(x.clone() for x in args)
    # inductor's own code cache (by default a shared /tmp/torchinductor_<user>, reused by content hash, created
    # without an owner check) is a fresh private directory inside the build's: nothing planted there enters a package
    with tempfile.TemporaryDirectory(dir=package.parent, prefix="inductor-") as private, \
            torch.random.fork_rng(devices=[]), warnings.catch_warnings():  # (a compile leaves torch's generator be)
        warnings.filterwarnings("ignore", category=FutureWarning, message=".*LeafSpec")  # torch's own pickling
        with _probe_while(probes if probes is not None else Path(private)):
            program = torch.export.export(_Chunk(function), example, strict=False)
        exported = time.perf_counter()
        with temporary_cache_dir(private), _wrapper_beside_kernels():
            torch._inductor.aoti_compile_and_package(program, package_path=str(package),
                                                     inductor_configs={**options, **BUILD_OPTIONS})
    log.info("compile cache: exported in %.1f s, compiled by AOTInductor in %.1f s", exported - start,
             time.perf_counter() - exported)


@contextlib.contextmanager
def _probe_while(directory: Path) -> Iterator[None]:
    """Inductor's probe of the CPU's vector ISAs (``valid_vec_isa_list``: compiled once a process, then cached),
    run in a thread while the body runs, its programs in ``directory``.  Its answer is the one lowering would find
    (the same function, cached); a probe that fails leaves lowering to probe again (and raise) itself."""
    import torch._inductor.codecache  # noqa: F401  (imported here, not first inside the thread beside the export)
    from torch._inductor import cpu_vec_isa
    from torch._inductor.runtime.cache_dir_utils import temporary_cache_dir

    if cpu_vec_isa.valid_vec_isa_list.cache_info().currsize:  # probed already in this process
        yield
        return

    def probe() -> None:
        with contextlib.suppress(Exception):
            cpu_vec_isa.valid_vec_isa_list()

    # (the directory is set in the environment for the probe's threads and children; the export reads no inductor
    # cache meanwhile, and the build's own directory is set only once the probe is done)
    with temporary_cache_dir(str(directory)):
        thread: threading.Thread | None = threading.Thread(target=probe, name="fuzzytorch-isa-probe", daemon=True)
        try:
            thread.start()
        except RuntimeError:  # no thread to be had: lowering probes by itself, as without the overlap
            thread = None
        try:
            yield
        finally:
            if thread is not None:
                thread.join()


@contextlib.contextmanager
def _wrapper_beside_kernels() -> Iterator[None]:
    """AOTInductor compiles the wrapper's C++ and then the kernels' (two compiler processes, one after the other,
    each on one core): inside, the wrapper's compile runs in a thread while the kernels' runs, and whatever is built
    next (the constants, the link) waits for both.  The same commands, so the same objects."""
    from torch._inductor import cpp_builder

    original = cpp_builder.CppBuilder.build
    pending: list[tuple[threading.Thread, list[BaseException]]] = []

    def join() -> None:
        while pending:
            thread, errors = pending.pop()
            thread.join()
            if errors:
                raise errors[0]

    def build(self: cpp_builder.CppBuilder) -> None:
        name = str(getattr(self, "_name", ""))
        if name.endswith(".wrapper") and getattr(self, "_compile_only", False) and not pending:
            errors: list[BaseException] = []

            def run() -> None:
                try:
                    original(self)
                except BaseException as error:  # raised where the build is joined
                    errors.append(error)

            thread = threading.Thread(target=run, name="fuzzytorch-wrapper-compile", daemon=True)
            try:
                thread.start()
            except RuntimeError:  # no thread to be had: compiled here, before the kernels, as without the overlap
                original(self)
                return
            pending.append((thread, errors))
            return
        if name.endswith(".kernel"):  # beside the wrapper
            try:
                original(self)
            finally:
                join()
            return
        join()  # the constants and the link need the wrapper's object
        original(self)

    cpp_builder.CppBuilder.build = build
    try:
        yield
        join()
    finally:
        cpp_builder.CppBuilder.build = original
        for thread, _ in pending:
            thread.join()
