"""The engine's compiled chunks and the greedy games (:mod:`~fuzzytorch.training.greedy`), built ahead of time and
kept on disk: a second run of a shape loads in well under a second what the first compiled.  Both compile through
:func:`ahead_of_time` (None where it fails or ``FUZZYTORCH_AOT=off``: the caller falls back to ``torch.compile``,
then to eager, each with a warning).

The chunk function is traced once by ``torch.export`` (non-strict: Python runs, no dynamo) and compiled by
AOTInductor into a package (``.pt2``: the chunk as a shared library, its constants, its call spec).  A package is
loaded by torch's C++ loader (``torch._C._aoti.AOTIModelPackageLoader``) and called with the flat tensors; no
tracing, no inductor, no C++ compiler on a warm start.  Every compiled chunk goes through this path, cached or not,
so a warm start and a fresh compile run the same shared library: the same numbers, bit for bit.

**Where.**  ``$FUZZYTORCH_COMPILE_CACHE`` when set (``off``, ``0``, ``false`` or ``no``: nothing is kept, each process
compiles into a temporary directory), else ``$XDG_CACHE_HOME/fuzzytorch/compiled`` (``~/.cache/...``).  The directory
is created ``0o700``; one that is a symbolic link, not owned by this user or writable by others is refused (a
warning, and the chunk compiles into a temporary directory): nothing is ever read from or written through a path
someone else could have planted.  A package is built in a fresh temporary directory inside it, renamed into place
under a name of its own SHA-256 (atomic), and then named by the key's record (``<key>.json``, written the same way,
holding that checksum); a package whose record, checksum or call spec does not match, or that fails to load, is
compiled again, with a warning.  At most :data:`MAX_PACKAGES` keys are kept (the least recently used go first).

**The key** (:func:`cache_key`) is everything that decides the compiled code: the engine's ``share`` key (the
configuration without seed, learner count and budget; the thread count; the game and agent classes), the dtype,
shape and strides of every input, the source of every loaded fuzzytorch module and of the modules that define the
tick's game and agents, torch's and Python's versions, the CPU (its ISA and flags), the C++ compiler and the
inductor options (the caller's and every build's own, :data:`~fuzzytorch.training.aot_build.BUILD_OPTIONS`).  The
seed never enters the compiled code (the engine shares one chunk between seeds in a process already), so one
package serves every seed, budget, pause and resume of a configuration and learner bucket.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import os
import re
import shutil
import stat
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Hashable, Sequence
from pathlib import Path

import torch
from torch import Tensor

from fuzzytorch.training import aot_build

log = logging.getLogger("fuzzytorch")

ENV = "FUZZYTORCH_COMPILE_CACHE"
OFF = ("off", "0", "false", "no")
# FUZZYTORCH_AOT=off: compile with torch.compile in every process instead (dynamo's tracing every time)
AOT_ENV = "FUZZYTORCH_AOT"
MAX_PACKAGES = 64
FORMAT = 1  # bumped when what a package holds or how it is called changes
COUNTS: Counter[str] = Counter()  # packages "built" and "loaded" by this process; dynamo's "export graphs"


Output = Tensor | tuple[Tensor, ...]


# ---------------------------------------------------------------------------------------------- where
def cache_directory() -> Path | None:
    """The directory packages are kept in, created if need be, or None: caching turned off, or a directory that is
    not safely this user's (a warning says why)."""
    setting = os.environ.get(ENV)
    if setting is not None and setting.strip().lower() in OFF:
        return None
    if setting:
        path = Path(setting).expanduser()
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        path = Path(base) / "fuzzytorch" / "compiled"
    path = Path(os.path.abspath(path))
    try:
        _make_private(path)
    except OSError as error:
        log.warning("engine: not keeping compiled chunks in %s (%s); compiling without a cache (set %s=off to "
                    "silence this)", path, error, ENV)
        return None
    return path


def _make_private(path: Path) -> None:
    """Create ``path`` (each missing part ``0o700``, never through a link) and check it is a private directory."""
    missing = []
    probe = path
    while not os.path.lexists(probe):
        missing.append(probe)
        probe = probe.parent
    for part in reversed(missing):
        try:
            os.mkdir(part, 0o700)
        except FileExistsError:
            pass
    _check_private(path)
    # nobody else may move the directory away or swap it for a link of theirs: every parent, of the path as given
    # and of the path it resolves to, is this user's or root's, and none that others may write lacks the sticky bit
    for parent in {*path.parents, *Path(os.path.realpath(path)).parents}:
        info = os.stat(parent)
        if hasattr(os, "getuid") and info.st_uid not in (0, os.getuid()):
            raise OSError(f"{parent} belongs to another user")
        if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not info.st_mode & stat.S_ISVTX:
            raise OSError(f"{parent} is writable by other users")


def _check_private(path: Path) -> None:
    info = os.lstat(path)
    if stat.S_ISLNK(info.st_mode):
        raise OSError(f"{path} is a symbolic link")
    if not stat.S_ISDIR(info.st_mode):
        raise OSError(f"{path} is not a directory")
    if hasattr(os, "getuid") and info.st_uid != os.getuid():
        raise OSError(f"{path} belongs to another user")
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise OSError(f"{path} is writable by other users")


# ---------------------------------------------------------------------------------------------- the key
@functools.lru_cache(maxsize=1)
def _environment() -> str:
    """What decides the compiled code besides the graph: torch, Python, the CPU, the C++ compiler."""
    import platform

    flags = model = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as file:
            for line in file:
                if line.startswith("flags") and not flags:
                    flags = line.split(":", 1)[1].strip()
                elif line.startswith("model name") and not model:
                    model = line.split(":", 1)[1].strip()
                if flags and model:
                    break
    except OSError:
        pass
    compiler = os.environ.get("CXX") or shutil.which("g++") or shutil.which("clang++") or ""
    try:
        info = os.stat(compiler) if compiler else None
        compiler += f":{info.st_size}:{info.st_mtime_ns}" if info else ""
    except OSError:
        pass
    inductor_env = sorted((k, v) for k, v in os.environ.items() if k.startswith(("TORCHINDUCTOR_", "TORCH_COMPILE")))
    return repr((torch.__version__, torch.version.git_version, sys.version, platform.machine(),
                 torch.backends.cpu.get_cpu_capability(), model, flags, compiler, inductor_env, FORMAT))


# Inductor's global settings that change the CPU code it generates (besides the options the engine passes), read
# where this process set them (a user's or a test's ``torch._inductor.config``).
INDUCTOR_SETTINGS = ("cpp.simdlen", "cpp.vec_isa_ok", "cpp.enable_floating_point_contract_flag",
                     "cpp.enable_unsafe_math_opt_flag", "cpp.dynamic_threads", "cpp.max_horizontal_fusion_size",
                     "cpp.fallback_scatter_reduce_sum", "fallback_random", "emulate_precision_casts", "freezing",
                     "max_fusion_size", "aggressive_fusion", "epilogue_fusion", "pattern_matcher")


def _inductor_config() -> str:
    """The :data:`INDUCTOR_SETTINGS` this process changed from their defaults ("" if none, or if
    ``torch._inductor.config`` was never imported: it is not imported for this, its import takes seconds)."""
    config = sys.modules.get("torch._inductor.config")
    if config is None:
        return ""
    changed = []
    try:
        values = config.get_config_copy()
    except Exception:
        return ""
    for name in INDUCTOR_SETTINGS:
        try:
            value, default = values[name], config._config[name].default
        except Exception:  # torch's private config API moved: the options passed are the key's only settings
            continue
        if value != default:
            changed.append((name, repr(value)))
    return repr(changed) if changed else ""


def _module_sources(names: Sequence[str]) -> str | None:
    """A hash of the source files of the modules ``names`` and of every loaded ``fuzzytorch`` module; None when
    one of them has no source file (a class defined in a notebook, ``python -c`` or ``exec``) or its file changed
    after this process started (the code running may not be the code on disk): such a chunk is not cached."""
    modules = {name for name in sys.modules if name == "fuzzytorch" or name.startswith("fuzzytorch.")}
    modules.update(names)
    digest = hashlib.sha256()
    for name in sorted(modules):
        source = _source_digest(name, getattr(sys.modules.get(name), "__file__", None))
        if source is None:
            return None
        digest.update(f"{name}:{source}".encode())
    return digest.hexdigest()


_STARTED = time.time()  # (this module is imported with the engine, before any chunk is compiled)


@functools.cache
def _source_digest(name: str, file: str | None) -> str | None:
    """The hash of module ``name``'s source, read once a process; None without a source file, or for a file
    modified after this process imported the engine."""
    if name in sys.builtin_module_names:  # (``object``'s module, in every class's MRO)
        return "builtin"
    if not file or not os.path.isfile(file):
        return None
    if os.stat(file).st_mtime > _STARTED:
        log.info("engine: %s changed after this process started; its chunks are compiled without the cache", file)
        return None
    with open(file, "rb") as source:
        return hashlib.sha256(source.read()).hexdigest()


def cache_key(share: Hashable, args: Sequence[Tensor], objects: Sequence[object], options: dict) -> str | None:
    """The key of the package that compiles ``share`` for the inputs ``args``; ``objects`` (the game, the agents)
    name the modules whose source enters the key besides fuzzytorch's own.  None (compile, keep nothing) where a
    module's source cannot vouch for the code (:func:`_module_sources`)."""
    modules = {cls.__module__ for obj in objects for cls in type(obj).__mro__}
    modules.update(m for obj in objects if isinstance(m := getattr(obj, "__module__", None), str))  # a function's
    sources = _module_sources(sorted(modules))
    if sources is None:
        return None
    inputs = [(str(x.dtype), tuple(x.shape), tuple(x.stride()), str(x.device)) for x in args]
    text = repr((share, inputs, sorted({**options, **aot_build.BUILD_OPTIONS}.items()), torch.get_num_threads(),
                 _environment(), _inductor_config(), sources))
    return hashlib.sha256(text.encode()).hexdigest()[:40]


# ---------------------------------------------------------------------------------------------- load or compile
def ahead_of_time(function: Callable[..., Output], args: Sequence[Tensor], share: Hashable | None,
                  objects: Sequence[object], options: dict, what: str = "engine") -> Callable[..., Output] | None:
    """``function`` exported and compiled by AOTInductor for ``args``, or loaded from the cache: what the engine's
    chunks and the greedy games (:mod:`~fuzzytorch.training.greedy`) both compile through.

    ``share`` says what ``function`` computes besides its inputs (a configuration; None: not kept, compiled into a
    temporary directory), ``objects`` the objects whose modules' sources enter the key (:func:`cache_key`).  None
    where ``FUZZYTORCH_AOT=off`` or the export or compile fail (a warning naming ``what``): the caller then compiles
    just in time (``torch.compile``), and runs eagerly where that fails too."""
    if os.environ.get(AOT_ENV, "").strip().lower() in OFF:
        return None
    try:
        key = None if share is None else cache_key(share, args, objects, options)
        return compiled_chunk(function, args, key, options)
    except Exception as error:  # an op AOTInductor cannot export or lower: torch.compile may still
        log.warning("%s: the ahead-of-time compile failed (%s: %s); compiling just in time", what,
                    type(error).__name__, str(error).splitlines()[0] if str(error) else "")
        return None


def compiled_chunk(function: Callable[..., Output], args: Sequence[Tensor], key: str | None,
                   options: dict) -> Callable[..., Output]:
    """``function`` compiled for ``args`` (it returns a tensor or a tuple of tensors and may write into its
    inputs): the package of
    ``key`` when the cache holds a good one, else exported, compiled, loaded and kept (when ``key`` and a cache
    directory are given).  Raises what the export or the compile raise."""
    directory = cache_directory() if key is not None else None
    if directory is not None:
        loaded = _load(directory, key, len(args))
        if loaded is not None:
            log.info("compile cache: loaded the package %s from %s", key, directory)
            loaded.record = directory / f"{key}.json"  # what forget() removes should its call fail
            return loaded
    with tempfile.TemporaryDirectory(dir=directory, prefix=".build-") as build:
        package = Path(build) / "chunk.pt2"
        _build(function, args, package, options, directory)
        COUNTS["built"] += 1
        loaded = _open(package, len(args))  # this process's own build, whatever another one writes meanwhile
        if directory is not None:
            try:
                _keep(directory, key, package, len(args))
            except OSError as error:  # the build is good: only the next process compiles again
                log.warning("engine: could not keep the compiled chunk in %s (%s: %s)", directory,
                            type(error).__name__, error)
    return loaded


def forget(function: Callable[..., Output]) -> None:
    """Remove the record of the package ``function`` was loaded from (if it was), so that no later process loads a
    package whose call failed (its file goes with the next pruning); a link in its place is removed, never followed."""
    record = getattr(function, "record", None)
    if record is not None:
        with contextlib.suppress(OSError):
            os.unlink(record)


def _keep(directory: Path, key: str, package: Path, inputs: int) -> None:
    """Move ``package`` into ``directory`` under a name of its own content, then point ``key``'s record at it:
    two processes that compile one key at once leave a record and a package that match."""
    digest = _sha256(package)
    name = f"{key}.{digest[:16]}.pt2"
    os.replace(package, directory / name)  # a rename: never writes through a link planted at the target
    handle, meta = tempfile.mkstemp(dir=directory, prefix=f".{key}.", suffix=".json.tmp")  # 0o600, O_EXCL
    with open(handle, "w", encoding="utf-8") as file:
        json.dump({"key": key, "package": name, "sha256": digest, "inputs": inputs, "torch": torch.__version__},
                  file)
    os.replace(meta, directory / f"{key}.json")
    _prune(directory)


def _build(function: Callable[..., Output], args: Sequence[Tensor], package: Path, options: dict,
           directory: Path | None) -> None:
    from torch._dynamo.utils import counters

    probes = None  # inductor's ISA probe's programs: beside the packages, as private, for the next process
    if directory is not None:
        with contextlib.suppress(OSError):
            _make_private(directory / "isa")
            probes = directory / "isa"

    graphs = counters["stats"]["unique_graphs"]
    try:
        aot_build.export_and_compile(function, args, package, options, probes)
    finally:  # (the export traces ``while_loop`` through dynamo: graphs that are no compile of their own)
        COUNTS["export graphs"] += counters["stats"]["unique_graphs"] - graphs


def _load(directory: Path, key: str, inputs: int) -> Callable[..., Output] | None:
    """The package of ``key`` in ``directory``, loaded, or None (none there; a bad one is reported and removed)."""
    meta = directory / f"{key}.json"
    if not os.path.lexists(meta):
        return None
    package = None
    try:
        with open(os.open(meta, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0)), encoding="utf-8") as file:
            record = json.load(file)
        name = record.get("package") if isinstance(record, dict) else None
        if not isinstance(name, str) or not re.fullmatch(rf"{key}\.[0-9a-f]{{16}}\.pt2", name):
            raise ValueError("its record names no package of this key")
        package = directory / name
        info = os.lstat(package)
        if not stat.S_ISREG(info.st_mode) or (hasattr(os, "getuid") and info.st_uid != os.getuid()):
            raise OSError(f"{name} is not a plain file of this user")
        if record.get("key") != key or record.get("inputs") != inputs:
            raise ValueError("its record names another chunk")
        if _sha256(package) != record.get("sha256"):
            raise ValueError("its checksum does not match (a corrupt or changed file)")
        loaded = _open(package, inputs)
        COUNTS["loaded"] += 1
        os.utime(meta)  # recently used: pruned last
        return loaded
    except Exception as error:  # any bad package is compiled again
        log.warning("compile cache: the package %s in %s cannot be used (%s: %s); compiling it again", key,
                    directory, type(error).__name__, error)
        for path in (meta, package):
            with contextlib.suppress(OSError, TypeError):
                os.unlink(path)
        return None


def _open(package: Path, inputs: int) -> Callable[..., Output]:
    """The package's function of its flat input tensors, returning its output (a tensor or a tuple of them)."""
    from torch.utils import _pytree as pytree

    loader = torch._C._aoti.AOTIModelPackageLoader(str(package), "model", False, 1, -1)
    in_spec, out_spec = (pytree.treespec_loads(spec) for spec in loader.get_call_spec())
    if in_spec.num_leaves != inputs:
        raise ValueError(f"its call spec takes {in_spec.num_leaves} inputs, not {inputs}")
    if not (out_spec.is_leaf() or (out_spec.type is tuple and all(c.is_leaf() for c in out_spec.children()))):
        raise ValueError("its call spec gives neither a tensor nor a tuple of tensors")
    run = loader.boxed_run
    if out_spec.is_leaf():
        def chunk(*args: Tensor) -> Output:
            return run(list(args))[0]
    else:
        def chunk(*args: Tensor) -> Output:
            return tuple(run(list(args)))

    chunk.loader = loader  # keeps the library loaded as long as the function lives
    return chunk


def _prune(directory: Path, orphan_age: float = 600.0) -> None:
    """Keep the records of the :data:`MAX_PACKAGES` most recently used keys and their packages; remove a package
    no record names once it is ``orphan_age`` seconds old (another process may be about to name it)."""
    def used(path: Path) -> float:
        try:
            return path.lstat().st_mtime
        except OSError:  # removed meanwhile by another process
            return 0.0

    records = sorted((p for p in directory.glob("*.json") if p.is_file() and not p.is_symlink()), key=used,
                     reverse=True)
    for old in records[MAX_PACKAGES:]:
        with contextlib.suppress(OSError):
            old.unlink()
    named = set()
    for record in records[:MAX_PACKAGES]:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            named.add(json.loads(record.read_text(encoding="utf-8")).get("package"))
    now = time.time()
    for package in directory.glob("*.pt2"):
        with contextlib.suppress(OSError):
            if package.name not in named and now - package.lstat().st_mtime > orphan_age:
                package.unlink()
    for left in (*directory.glob(".build-*"), *directory.glob(".*.json.tmp")):  # what a killed process left
        with contextlib.suppress(OSError):
            if now - left.lstat().st_mtime > 6 * orphan_age:
                if left.is_dir() and not left.is_symlink():
                    shutil.rmtree(left)
                else:
                    left.unlink()


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0)), "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()

