"""Safe writes: every file fuzzytorch creates (results, checkpoints, the report, the lock) goes through here.

- A file is written into a temporary file of a unique name in the same directory (created with ``O_EXCL``, so it
  is never a file someone planted), flushed, then renamed over the target (``os.replace``, atomic): a reader, a
  crash or a ``kill -9`` sees the old file or the new one, never half of one.
- A target that is a symbolic link is refused (:class:`UnsafePath`), never written through: a planted
  ``report.md -> ~/precious.txt`` leaves ``precious.txt`` as it was.
- A name read from a file (a method, a game) is data, never a path part: :func:`safe_name` makes a slug of it.
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

TEMPORARY_SUFFIX = ".tmp"  # what a temporary file's name ends with: `.<name>.<random>.tmp`


def _file_mode() -> int:
    """The mode a new file gets here (0o666 less the umask): a temporary file is created 0o600, then given it."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


FILE_MODE = _file_mode()


class UnsafePath(OSError):
    """A path fuzzytorch refuses to write: a symbolic link, or a name that is not a plain file name."""


def refuse_symlink(path: str | os.PathLike) -> None:
    """Raise :class:`UnsafePath` if ``path`` is a symbolic link (it would be written through)."""
    if Path(path).is_symlink():
        raise UnsafePath(f"{path} is a symbolic link; fuzzytorch writes only files of its own there, never through "
                         "a link (remove it)")


def write_with(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> None:
    """Write ``path`` atomically: ``write(file)`` fills a new temporary file beside it, which then replaces it.

    Args:
        path: the target; a symbolic link there is refused (:class:`UnsafePath`).
        write: called with the temporary file, open for binary writing (e.g. ``lambda f: torch.save(obj, f)``).

    Examples::

        write_with(out / "figure.png", lambda file: fig.savefig(file, format="png"))
    """
    path = Path(path)
    refuse_symlink(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMPORARY_SUFFIX)
    try:
        with os.fdopen(fd, "wb") as file:
            if hasattr(os, "fchmod"):  # POSIX
                os.fchmod(fd, FILE_MODE)
            write(file)
            file.flush()
            os.fsync(file.fileno())
        refuse_symlink(path)  # planted while we wrote
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`write_with`)."""
    data = text.encode("utf-8")
    write_with(path, lambda file: file.write(data))


def remove_temporaries(directory: str | os.PathLike, name: str) -> list[Path]:
    """Remove the temporary files that a killed writer of ``directory/name`` left (``.<name>.*.tmp``); returns
    them.  Call it only while no other process writes there (e.g. holding the run directory's lock)."""
    left = [p for p in Path(directory).glob(f".{glob_escape(name)}.*{TEMPORARY_SUFFIX}")
            if p.is_file() and not p.is_symlink()]
    for path in left:
        path.unlink(missing_ok=True)
    return left


def glob_escape(name: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", name)


def open_exclusive(path: str | os.PathLike) -> int:
    """Open ``path`` for reading and writing, creating it, never through a symbolic link (``O_NOFOLLOW``); returns
    the file descriptor.  Raises :class:`UnsafePath` for a link."""
    try:
        return os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0),
                       0o644)
    except OSError as error:
        if Path(path).is_symlink():
            raise UnsafePath(f"{path} is a symbolic link; fuzzytorch writes only files of its own there, never "
                             "through a link (remove it)") from None
        raise error


def safe_name(text: object, max_length: int = 64) -> str:
    """A file-name part made from ``text`` (a value read from a file): letters, digits, ``_``, ``-`` and ``.``
    kept, anything else (``/``, ``..``, spaces, control characters) replaced by ``_``, no leading dot, at most
    ``max_length`` characters; never empty.

    Examples::

        >>> safe_name("x/../../PWNED")
        'x_.._.._PWNED'
        >>> safe_name("..")
        '_'
    """
    slug = re.sub(r"[^A-Za-z0-9_.-]", "_", str(text))[:max_length].lstrip(".")
    return slug or "_"
