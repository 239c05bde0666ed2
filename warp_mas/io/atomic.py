"""Atomic file writes: write to a temporary file in the target's folder, then rename it into place.

Readers of the target see either the old file or the complete new one, never a half-written
file; on any exception the temporary file is removed and the target is left untouched.
Every writer in :mod:`warp_mas.io` goes through :func:`atomic_path` or :func:`atomic_write`.
"""

from __future__ import annotations

import os
import secrets
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Iterator

#: Marker in the names of temporary files, so that a stray one is easy to recognise.
TEMP_MARKER = ".tmp-"

#: Longest part of the target's name kept in a temporary file's name.
TEMP_NAME_CHARS = 96


def as_path(path, argument: str = "path") -> Path:
    """Return ``path`` as a :class:`~pathlib.Path`, or raise ``TypeError`` naming the argument."""
    if isinstance(path, (str, os.PathLike)) and not isinstance(path, bytes):
        result = Path(path)
        if str(result) in ("", "."):
            raise ValueError(f"{argument} must name a file, got {path!r}")
        return result
    raise TypeError(f"{argument} must be a str or os.PathLike, got {type(path).__name__}: {path!r}")


def _create_temp(target: Path) -> Path:
    """Create an empty, unique temporary file next to ``target`` and return its path.

    The name keeps the target's suffix (some writers pick a format from it) and starts with a
    dot. The file is created with mode ``0o666`` filtered by the process umask, as ``open`` would.
    Long names are shortened (to ``TEMP_NAME_CHARS``), so that a temporary name, and the
    temporary name of a temporary file, stay within the file system's limit when the target's
    name does.
    """
    stem = target.name if len(target.name) <= TEMP_NAME_CHARS else target.name[:TEMP_NAME_CHARS]
    for _ in range(100):
        temp = target.with_name(f".{stem}{TEMP_MARKER}{secrets.token_hex(4)}{target.suffix}")
        try:
            fd = os.open(temp, os.O_CREAT | os.O_EXCL | os.O_WRONLY | getattr(os, "O_BINARY", 0), 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return temp
    raise FileExistsError(f"could not create a temporary file next to {target}")


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_BINARY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    """Flush a folder entry to disk where the platform allows it (POSIX); best effort."""
    if os.name != "posix":
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _remove_quietly(path: Path) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


@contextmanager
def atomic_path(path, *, durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` when the block succeeds.

    For writers that take a file name (OpenEXR, ``wp.Volume.save_to_nvdb``). The temporary file
    already exists (empty) when the block starts; the writer may overwrite or replace it.

    Parameters
    ----------
    path : str or os.PathLike
        The final file. Its parent folder is created if missing.
    durable : bool, optional
        ``fsync`` the file before the rename and the folder after it, so that a power cut
        leaves either the old or the new file.

    Yields
    ------
    pathlib.Path
        Where to write, in the same folder as ``path`` (so the rename is atomic).

    Raises
    ------
    FileNotFoundError
        If the block ends without the temporary file existing.

    Notes
    -----
    On any exception (``KeyboardInterrupt`` included) the temporary file is removed, the target
    is left as it was, and the exception propagates. A parent folder created for the target
    stays (removing it could race with another writer into the same new folder).
    """
    target = as_path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temp = _create_temp(target)
    try:
        yield temp
        if not temp.is_file():
            raise FileNotFoundError(f"the writer left no file at the temporary path {temp}")
        if durable:
            _fsync_file(temp)
        os.replace(temp, target)
    except BaseException:
        _remove_quietly(temp)
        raise
    if durable:
        _fsync_dir(target.parent)


@contextmanager
def atomic_write(path, mode: str = "wb", *, durable: bool = True, **open_kwargs) -> Iterator[IO]:
    """Open a temporary file next to ``path`` for writing; rename it onto ``path`` on success.

    Parameters
    ----------
    path : str or os.PathLike
        The final file. Its parent folder is created if missing.
    mode : {"wb", "w"}, optional
        Binary or text mode.
    durable : bool, optional
        ``fsync`` before the rename (see :func:`atomic_path`).
    **open_kwargs
        Passed to :func:`open` (``encoding``, ``newline``, ...).

    Yields
    ------
    file object
        Open for writing; closed by the context manager.

    Examples
    --------
    >>> with atomic_write("out/notes.txt", "w", encoding="utf-8") as f:  # doctest: +SKIP
    ...     f.write("done")
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"mode must be 'wb' or 'w', got {mode!r}")
    with atomic_path(path, durable=durable) as temp:
        with open(temp, mode, **open_kwargs) as handle:
            yield handle
            handle.flush()
