"""A run directory holds one run: its checks (before anything is written), its lock, its leftovers.

- :func:`check_run_directory` looks without writing: a path that is a file, a parent that is a file, a name too
  long for the file system, a directory another live run holds, or one holding another run's records
  (:data:`RUN_RECORDS`) is refused with one line (:class:`RunRefused`).  ``train.py`` calls it before Hydra
  creates anything.
- :func:`claim_run_directory` holds the directory for the run (an ``flock`` on :data:`LOCK_FILE`, opened without
  following a link and removed when the run ends), checks again under the lock, and clears what a killed run left:
  its temporary files (``.last.pt.*.tmp``) and, of a run killed before its first checkpoint (nothing to resume),
  its TensorBoard curves.
"""

from __future__ import annotations

import errno
import logging
import os
import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from fuzzytorch._io import UnsafePath, open_exclusive, remove_temporaries

log = logging.getLogger("fuzzytorch")

LOCK_FILE = ".fuzzytorch.lock"
# What records a run in its directory: a directory holding one of them holds another run (unless it is resumed).
RUN_RECORDS = ("results.json", "last.pt", "best.pt")
# What a run writes into its directory (Hydra's .hydra/ and train.log are written by train.py once it holds it).
RUN_FILES = (*RUN_RECORDS, "tensorboard")


class RunRefused(ValueError):
    """A run refused before anything was built (its directory holds another run, or is in use, or cannot be one;
    its learners need more memory than there is).  The message is one line that says why and what to do."""


def _own_directory() -> str:
    return "give this one its own (hydra.run.dir=...)"


def check_path(out: Path) -> None:
    """Refuse a run directory that cannot be one: a file, under a file, or with a name too long."""
    out = Path(out)
    try:
        limit = os.pathconf(out.absolute().anchor, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        limit = 255
    for part in out.absolute().parts:
        if len(os.fsencode(part)) > limit:
            raise RunRefused(f"the run directory {str(out)[:80]}…: a name in it is {len(os.fsencode(part))} bytes "
                             f"long, more than the {limit} the file system takes; {_own_directory()}")
    if out.exists() and not out.is_dir():
        raise RunRefused(f"{out} is a file, not a directory; {_own_directory()}")
    for parent in out.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise RunRefused(f"{parent} (a parent of the run directory {out}) is a file; {_own_directory()}")
            break


def _is_own_resume(out: Path, resume: str | None) -> bool:
    return resume is not None and Path(resume).resolve() == (out / "last.pt").resolve()


def _other_run(out: Path, resume: str | None) -> None:
    found = [name for name in RUN_FILES if (out / name).exists() or (out / name).is_symlink()]
    if set(found) & set(RUN_RECORDS) and not _is_own_resume(out, resume):
        raise RunRefused(f"{out} already holds another run ({', '.join(found)}); a run directory holds one run: "
                         f"{_own_directory()}, or continue that one with resume={out / 'last.pt'}")


def _holder(fd: int) -> str:
    os.lseek(fd, 0, os.SEEK_SET)
    return os.read(fd, 200).decode(errors="replace").strip() or "another process"


def _in_use(out: Path, holder: str) -> RunRefused:
    return RunRefused(f"{out} is in use by another run ({holder}); a run directory holds one run: {_own_directory()}")


def check_run_directory(out: str | os.PathLike, resume: str | None = None) -> None:
    """Refuse, without writing anything, a directory that cannot hold this run (see the module docstring);
    ``resume``: the checkpoint the run continues (its own directory's ``last.pt`` may be continued there)."""
    out = Path(out)
    check_path(out)
    if not out.is_dir():
        return
    lock = out / LOCK_FILE
    if lock.is_symlink():
        raise RunRefused(f"{lock} is a symbolic link; fuzzytorch never writes through one (remove it)")
    if lock.exists():
        import fcntl

        fd = os.open(lock, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise _in_use(out, _holder(fd)) from None
        finally:
            os.close(fd)
    _other_run(out, resume)


def _lock(out: Path) -> int:
    """The file descriptor of the run's lock, held; refuses a directory another live run holds."""
    try:
        import fcntl
    except ImportError:  # no POSIX locks (Windows): only the check for another run's files
        fcntl = None
    path = out / LOCK_FILE
    for _ in range(3):  # the previous holder may remove the file between our open and our lock: open it again
        try:
            fd = open_exclusive(path)
        except UnsafePath as error:
            raise RunRefused(str(error)) from None
        if fcntl is None:
            return fd
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise _in_use(out, holder) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path, follow_symlinks=False).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, f"pid {os.getpid()} since {time.strftime('%Y-%m-%d %H:%M:%S')}".encode())
            return fd
        os.close(fd)
    raise _in_use(out, "another process")


def _clear_leftovers(out: Path) -> None:
    """What a killed run left: temporary files, and the curves of a run with nothing to resume."""
    for name in RUN_FILES[:3]:
        for path in remove_temporaries(out, name):
            log.info("removed %s, left by a run that was killed while writing it", path)
    tensorboard = out / "tensorboard"
    if tensorboard.is_dir() and not tensorboard.is_symlink() and not any((out / n).exists() for n in RUN_RECORDS):
        log.warning("%s holds a run that stopped before its first checkpoint (nothing to resume): starting afresh, "
                    "its TensorBoard curves removed", out)
        shutil.rmtree(tensorboard)


@contextmanager
def claim_run_directory(out: str | os.PathLike, resume: str | None = None) -> Iterator[None]:
    """Hold ``out`` for this run (see the module docstring); the lock file is removed when the run ends, however it
    ends.  ``resume``: the checkpoint the run continues (its own directory's ``last.pt`` may be continued there)."""
    out = Path(out)
    check_path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise RunRefused(f"cannot create the run directory {out}: {error.strerror or error}") from None
    fd = _lock(out)
    try:
        _other_run(out, resume)
        _clear_leftovers(out)
        yield
    finally:
        try:
            if os.fstat(fd).st_ino == os.stat(out / LOCK_FILE, follow_symlinks=False).st_ino:
                (out / LOCK_FILE).unlink()
        except OSError as error:
            if error.errno != errno.ENOENT:
                raise
        os.close(fd)  # releases the lock
