"""The output files of one run, written as one transaction.

A run names every file it will write up front (:meth:`Outputs.path`). Each name gets a
temporary file next to it at once, so that a folder that cannot be written, or an output that
would overwrite one of the run's own inputs, is found before any work. Writers write to the
temporary paths; :meth:`Outputs.commit` renames them all onto their final names at the end.
:meth:`Outputs.rollback` (after a failure or an interrupt) removes only the temporary files and
the folders this run created: every file that existed before the run is left exactly as it was.

    outputs = Outputs("out", inputs=input_paths(scene, "scene.toml"))
    exr, png = outputs.path("scene.exr"), outputs.path("scene.png")
    with outputs:                     # commit on success, rollback on any exception
        write_exr(exr, result)
        write_png(png, image)
    outputs.final(exr)                # -> out/scene.exr
"""

from __future__ import annotations

import os
import signal
import threading
from contextlib import contextmanager
from pathlib import Path

from .atomic import _create_temp, _fsync_dir, _remove_quietly

__all__ = ["Outputs", "OutputPathError", "input_paths", "check_folder"]


class OutputPathError(ValueError):
    """An output path that cannot be used: below a file, or one of the run's own inputs."""


def input_paths(scene=None, source=None) -> list[Path]:
    """The files a run reads: the scene file ``source`` and every data file its objects came from."""
    paths = [] if source is None else [Path(source)]
    for obj in getattr(scene, "objects", None) or ():
        origin = getattr(obj, "source", None)
        if origin:
            paths.append(Path(origin))
    return paths


def check_folder(folder, argument: str = "outdir") -> Path:
    """``folder`` as a Path, if it is a folder or can be created as one (nothing is created).

    Raises :class:`OutputPathError` when it, or a folder above it, is an existing file.
    """
    folder = Path(folder)
    probe = folder
    while True:
        if probe.exists():
            if not probe.is_dir():
                where = "exists and is not a folder" if probe == folder else f"is below {str(probe)!r}, which is a file"
                raise OutputPathError(f"{argument} {str(folder)!r} {where}")
            return folder
        if probe.parent == probe:
            return folder
        probe = probe.parent


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


@contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM back while the renames run (they arrive right after)."""
    held = {signal.SIGINT, signal.SIGTERM}
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


class Outputs:
    """Files written by one run: all replaced at the end, or none.

    Parameters
    ----------
    outdir : str or os.PathLike
        Folder of the outputs; created (with missing parents) on the first :meth:`path`.
    inputs : iterable of path, optional
        Files the run reads. An output that is one of them is refused.
    argument : str, optional
        How error messages name the folder (``"-o/--outdir"`` on the command line).
    """

    def __init__(self, outdir, inputs=(), argument: str = "outdir"):
        self.argument = argument
        self.outdir = check_folder(outdir, argument)
        self.inputs = [Path(p) for p in inputs]
        self.created_dirs: list[Path] = []
        self._pending: dict[Path, Path] = {}   # temporary -> final
        self.committed = False

    def make_folder(self):
        """Create the output folder (and missing parents) now; rollback removes what this created."""
        missing = []
        probe = self.outdir
        while not probe.exists() and probe.parent != probe:
            missing.append(probe)
            probe = probe.parent
        for folder in reversed(missing):
            try:
                folder.mkdir()
            except FileExistsError:
                continue
            self.created_dirs.append(folder)

    def path(self, name: str) -> Path:
        """Reserve ``outdir/name``: return the temporary path to write it to."""
        final = self.outdir / name
        for source in self.inputs:
            if _same_file(final, source):
                raise OutputPathError(f"output {str(final)!r} is one of this run's inputs ({str(source)!r}); "
                                      f"choose another {self.argument}")
        if final in self._pending.values():
            raise OutputPathError(f"output {str(final)!r} is named twice")
        if final.is_dir():
            raise OutputPathError(f"output {str(final)!r} is an existing folder")
        self.make_folder()
        temp = _create_temp(final)
        self._pending[temp] = final
        return temp

    def final(self, temp: Path) -> Path:
        """The final path of a temporary path from :meth:`path`."""
        return self._pending.get(Path(temp), Path(temp))

    @property
    def finals(self) -> list[Path]:
        return list(self._pending.values())

    def commit(self) -> list[Path]:
        """Rename every temporary file onto its final name; returns the final paths."""
        for temp in self._pending:
            if not temp.is_file():
                raise FileNotFoundError(f"the writer left no file at the temporary path {temp}")
        with _signals_held():
            for temp, final in self._pending.items():
                os.replace(temp, final)
            self.committed = True
        _fsync_dir(self.outdir)
        return self.finals

    def rollback(self):
        """Remove the temporary files and the folders this run created; nothing else."""
        if self.committed:
            return
        for temp in self._pending:
            _remove_quietly(temp)
        for folder in reversed(self.created_dirs):
            try:
                folder.rmdir()
            except OSError:
                break

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if kind is None:
            try:
                self.commit()
            except BaseException:
                self.rollback()
                raise
        else:
            self.rollback()
        return False
