"""One writer per output, folder or file: a lock that a dead process does not keep, and a folder left as found on
failure.

:func:`claim` takes ``FOLDER/.swim-lock`` with ``fcntl.flock`` (the kernel drops it when its process dies, even
by SIGKILL), so a second command on the same folder is refused with an error naming the one that holds it.
Holding the lock, it removes the stale temporaries of dead writers (:func:`swim.atomic.remove_stale_temporaries`)
before the command resumes. The lock file is removed on release; if the command fails and the folder did not exist
before, the folders it created are removed again when nothing but empty folders is left in them.

A single-file output (a PNG, a JSON) is held the same way by :func:`claim_file`, with the lock ``.<name>.swim-lock``
beside the file.

Claims nest: a process may claim a folder it already holds (a command and the library function it calls). Under
``torchrun`` only rank 0 claims; the other ranks of the same job write nothing of their own.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
from typing import Callable, Iterator

from swim.atomic import HOST, remove_stale_temporaries
from swim.errors import OutputError

LOCK = ".swim-lock"
_held: dict[str, list[int]] = {}  # realpath -> [fd, depth] of the outputs this process holds


def _acquire(output: Path, command: str, path: Path) -> int:
    """Lock ``path`` and return its descriptor; raise OutputError naming ``output`` if another process holds it."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").split(maxsplit=2)
            os.close(fd)
            who = f"`{holder[2].strip()}` (pid {holder[0]} on {holder[1]})" if len(holder) == 3 else "another process"
            raise OutputError(f"{output}: in use by {who}; wait for it to finish or stop it, "
                              "or write elsewhere (another --out)") from None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:  # else the holder removed the file as we opened it: lock the new one
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()} {HOST} {command}\n".encode(), 0)
    return fd


def _release(path: Path, fd: int) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)
    os.close(fd)


def _first_missing(folder: Path) -> Path | None:
    """The outermost of ``folder`` and its parents that does not exist (what ``mkdir(parents=True)`` creates)."""
    missing = None
    for p in (folder, *folder.parents):
        if p.exists():
            break
        missing = p
    return missing


def _remove_if_empty(top: Path) -> None:
    """Remove ``top`` and the folders in it when they hold no file."""
    if any(p.is_file() or p.is_symlink() for p in top.rglob("*")):
        return
    for p in sorted(top.rglob("*"), key=lambda q: len(q.parts), reverse=True):
        p.rmdir()
    top.rmdir()


@contextlib.contextmanager
def claim(folder: str | Path, command: str) -> Iterator[Path]:
    """Hold ``folder`` (created if missing) for ``command`` while the block runs; see the module docstring."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{folder}: exists and is not a folder; give a folder (or a new name) as the output")
    if os.environ.get("RANK", "0") != "0":
        yield folder
        return
    created = _create(folder, "the output folder")
    with _hold(folder, folder / LOCK, created, command, lambda: remove_stale_temporaries(folder, owned=True)):
        yield folder


def file_lock(path: Path) -> Path:
    """The lock of the single-file output ``path``: ``.<name>.swim-lock`` beside it."""
    return path.parent / f".{path.name}{LOCK}"


@contextlib.contextmanager
def claim_file(path: str | Path, command: str) -> Iterator[Path]:
    """Hold the single-file output ``path`` (a PNG, a JSON) for ``command`` while the block runs: a second command
    writing the same file is refused in one line, as for folders (:func:`claim`), by the lock :func:`file_lock`.
    The block writes the file atomically; its folder is created if missing, and removed again if the block fails
    leaving it empty."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder; give a file name as the output")
    if os.environ.get("RANK", "0") != "0":
        yield path
        return
    created = _create(path.parent, "the output's folder")
    with _hold(path, file_lock(path), created, command):
        yield path


def _create(folder: Path, what: str) -> Path | None:
    """Create ``folder`` and its missing parents; returns the outermost one created (None: it existed)."""
    created = _first_missing(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot create {what} ({exc.strerror})") from None
    return created


@contextlib.contextmanager
def _hold(output: Path, lock: Path, created: Path | None, command: str,
          on_acquired: Callable[[], object] | None = None) -> Iterator[None]:
    """Hold ``lock`` for ``output`` while the block runs (nested claims of the same output pass); on failure remove
    ``created`` when nothing but empty folders is in it."""
    key = os.path.realpath(output)
    if key in _held:
        _held[key][1] += 1
        try:
            yield
        finally:
            _held[key][1] -= 1
        return
    fd = _acquire(output, command, lock)
    _held[key] = [fd, 1]
    ok = False
    try:
        if on_acquired is not None:
            on_acquired()
        yield
        ok = True
    finally:
        del _held[key]
        _release(lock, fd)
        if not ok and created is not None and created.exists():
            _remove_if_empty(created)
