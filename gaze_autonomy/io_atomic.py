"""Atomic writes: a temporary file (or folder) beside the target, then a rename.

An interrupted run leaves either the old output or none, never a half-written one. A target
that cannot be written (a folder where a file is asked for, a file where a folder must be
created, no permission) raises :class:`OutputError` naming the path; commands call
:func:`check_output_file` / :func:`check_output_dir` before long work, so a bad ``--out``
fails at once and leaves nothing behind.
"""

import errno
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from gaze_autonomy.errors import OutputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _reason(e: OSError) -> str:
    return {
        errno.EACCES: "permission denied",
        errno.EPERM: "operation not permitted",
        errno.EROFS: "read-only file system",
        errno.ENOSPC: "no space left on the device",
    }.get(e.errno, e.strerror or type(e).__name__)


def _make_parent(path: Path, option: str) -> None:
    """Creates ``path``'s parent folders; OutputError if a file is in the way or not allowed."""
    for parent in reversed((path, *path.parents)[1:]):
        if parent.exists() and not parent.is_dir():
            raise OutputError(
                f"{option} {path}: {parent} is a file, not a folder; choose another path"
            )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(
            f"{option} {path}: cannot create folder {path.parent} ({_reason(e)}); choose a"
            " folder you may write in"
        ) from None


def check_output_file(path: Path, option: str = "output") -> Path:
    """Checks, creating nothing, that a file can be written at ``path``; returns it.

    Raises OutputError if ``path`` is a folder, a parent is a file, or the nearest existing
    folder is not writable. ``option`` names the command-line option in the message.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a folder; give a file name (e.g. {path}/out)")
    _check_ancestor(path, option)
    return path


def check_output_dir(path: Path, option: str = "output") -> Path:
    """Checks, creating nothing, that a folder can be created or filled at ``path``.

    Raises OutputError if ``path`` is a file, a parent is a file, or it is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path}: is a file; give a folder")
    _check_ancestor(path, option)
    return path


def _check_ancestor(path: Path, option: str) -> None:
    """The nearest existing parent of ``path`` must be a folder this process can write in."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{option} {path}: {parent} is a file, not a folder; choose another path")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=parent)
    except OSError as e:
        raise OutputError(
            f"{option} {path}: cannot write in {parent} ({_reason(e)}); choose a folder you may"
            " write in"
        ) from None
    os.close(fd)
    os.unlink(tmp)


def write_bytes_atomic(path: Path, data: bytes, option: str = "output") -> None:
    """Writes ``data`` to ``path`` via a temp file in the same folder and ``os.replace``."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a folder; give a file name (e.g. {path}/out)")
    _make_parent(path, option)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:
        raise OutputError(
            f"{option} {path}: cannot write ({_reason(e)}); choose a folder you may write in"
        ) from None
    try:
        # mkstemp creates 0600 files; give the output the mode a plain open() would.
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(
            f"{option} {path}: cannot write ({_reason(e)}); choose a folder you may write in"
        ) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: Path, text: str, option: str = "output") -> None:
    """Text form of :func:`write_bytes_atomic` (UTF-8, newlines as given)."""
    write_bytes_atomic(path, text.encode("utf-8"), option)


@contextmanager
def atomic_directory(path: Path, option: str = "output") -> Iterator[Path]:
    """Yields a temp folder to fill; on success it replaces ``path`` whole, else it is removed.

    Raises OutputError if ``path`` is a file or its folder cannot be written.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path}: is a file; give a folder")
    _make_parent(path, option)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    except OSError as e:
        raise OutputError(
            f"{option} {path}: cannot write ({_reason(e)}); choose a folder you may write in"
        ) from None
    try:
        # mkdtemp creates a 0700 folder; give it the mode a plain mkdir would.
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
