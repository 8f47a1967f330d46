"""One writer per output folder: a lock that a dead process does not keep, and a folder left as found on failure.

:func:`claim` takes ``FOLDER/.swim-lock`` with ``fcntl.flock`` (the kernel drops it when its process dies, even
by SIGKILL), so a second command on the same folder is refused with an error naming the one that holds it.
Holding the lock, it removes the stale temporaries of dead writers (:func:`swim.atomic.remove_stale_temporaries`)
before the command resumes. The lock file is removed on release; if the command fails and the folder did not exist
before, the folders it created are removed again when nothing but empty folders is left in them.

Claims nest: a process may claim a folder it already holds (a command and the library function it calls). Under
``torchrun`` only rank 0 claims; the other ranks of the same job write nothing of their own.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
from typing import Iterator

from swim.atomic import HOST, remove_stale_temporaries
from swim.errors import OutputError

LOCK = ".swim-lock"
_held: dict[str, list[int]] = {}  # realpath -> [fd, depth] of the folders this process holds


def _acquire(folder: Path, command: str) -> int:
    """Lock ``folder/.swim-lock`` and return its descriptor; raise OutputError if another process holds it."""
    path = folder / LOCK
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").split(maxsplit=2)
            os.close(fd)
            who = f"`{holder[2].strip()}` (pid {holder[0]} on {holder[1]})" if len(holder) == 3 else "another process"
            raise OutputError(f"{folder}: in use by {who}; wait for it to finish or stop it, "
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


def _release(folder: Path, fd: int) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(folder / LOCK)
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
    created = _first_missing(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot create the output folder ({exc.strerror})") from None
    key = os.path.realpath(folder)
    if key in _held:
        _held[key][1] += 1
        try:
            yield folder
        finally:
            _held[key][1] -= 1
        return
    fd = _acquire(folder, command)
    _held[key] = [fd, 1]
    ok = False
    try:
        remove_stale_temporaries(folder, owned=True)
        yield folder
        ok = True
    finally:
        del _held[key]
        _release(folder, fd)
        if not ok and created is not None and created.exists():
            _remove_if_empty(created)
