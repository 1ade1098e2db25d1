"""Atomic file output: a file appears complete under its final name, or not at all."""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The temporary file lives in the target's folder (so the rename is atomic on
    POSIX), is flushed to disk before the rename, and is removed if the block
    raises: an interrupted write never leaves a truncated file under the final
    name. Missing parent folders are created. A symbolic link is written
    through, as ``open`` would: the file it points to is replaced and the link
    kept. A file that is replaced keeps its permissions; a new one gets those
    ``open`` would give it.

    Raises
    ------
    OSError
        If ``path`` is a folder, a pipe, socket or device (a rename would put a
        regular file in its place: ``/dev/null`` for a root user), or cannot be
        written.
    """
    target = Path(path)
    if target.is_symlink():
        target = Path(os.path.realpath(target))
    if target.is_dir():
        raise OSError(errno.EISDIR, "is a folder, in the way of the file", str(target))
    if target.exists() and not target.is_file():
        raise OSError(
            errno.EINVAL, "is a pipe, socket or device, not a file: give a file name", str(target)
        )
    mode = stat.S_IMODE(target.stat().st_mode) if target.exists() else None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write there ({exc.strerror})", str(target)) from None
    os.close(fd)
    tmp_path = Path(tmp)
    if mode is None:  # mkstemp makes the file private (0600); open() would not
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    os.chmod(tmp_path, mode)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, target)
    finally:
        tmp_path.unlink(missing_ok=True)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     target = Path(folder) / "sub" / "out.bin"
    ...     atomic_write_bytes(target, b"abc")  # makes sub/ as needed
    ...     target.read_bytes(), sorted(p.name for p in target.parent.iterdir())
    (b'abc', ['out.bin'])
    """
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def existing_file(path: str | os.PathLike[str], error: type[Exception]) -> Path:
    """``path`` as a Path if it is a file; otherwise raise ``error`` naming it (one line)."""
    path = Path(path)
    if path.is_dir():
        raise error(f"{path}: is a directory, not a file")
    if path.exists() and not path.is_file():
        raise error(f"{path}: is a pipe, socket or device, not a file: save it to a file first")
    if not path.is_file():
        raise error(f"{path}: no such file")
    return path
