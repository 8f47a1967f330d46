"""Atomic file and directory writes: a reader sees the old content or the new, never a partial file.

Every temporary a writer makes beside its target is named ``.<target>.swimtmp~<host>~<pid>~<token>``
(``swimold`` for the previous version of a directory being replaced), so it can be recognised and its
writer identified. A writer killed with SIGKILL skips its ``finally`` and leaves its temporary behind;
:func:`remove_stale_temporaries` removes those of dead writers (never those of a live one) and puts back a
directory whose replacement was cut short. Commands call it through :func:`swim.data.lock.claim`.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import shutil
import socket
from pathlib import Path
from typing import Callable, Iterator

from swim.errors import OutputError, SwimError

HOST = re.sub(r"[^A-Za-z0-9_.-]", "_", socket.gethostname()) or "host"
_TEMP = re.compile(r"^\.(?P<target>.+)\.(?P<kind>swimtmp|swimold)~(?P<host>[A-Za-z0-9_.-]+)~(?P<pid>\d+)~[0-9a-f]+$")
# names of swim before temporaries were tagged (tempfile.mkstemp/mkdtemp, ".<name>.old", ".<video>.partial"):
# removed only by an owner
_LEGACY = re.compile(r"^\.(?P<target>.+?)(?:\.[A-Za-z0-9_]{8}\.tmp|\.partial|\.(?P<old>old))$")
_FULL = (errno.ENOSPC, errno.EDQUOT)
_MIN_FREE = 1 << 20  # a write that fails with less free space than this is reported as a full disk


def temporary_name(target: str, kind: str = "swimtmp") -> str:
    """The name of a new temporary for ``target`` (a file or folder name) made by this process."""
    return f".{target}.{kind}~{HOST}~{os.getpid()}~{secrets.token_hex(4)}"


def is_temporary(name: str) -> bool:
    """Whether ``name`` is a temporary of an atomic writer (tagged, or of a swim from before the tags)."""
    return bool(_TEMP.match(name) or _LEGACY.match(name))


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _writer_dead(name: str, owned: bool) -> bool:
    """A temporary whose writer is gone: on this host a dead pid; elsewhere (or untagged) only if ``owned``."""
    m = _TEMP.match(name)
    if m is None:
        return owned and bool(_LEGACY.match(name))
    if m["host"] == HOST:
        return int(m["pid"]) != os.getpid() and not pid_alive(int(m["pid"]))
    return owned


def _restores(name: str) -> str | None:
    """The target a stale ``old`` copy belongs to, or None for a plain temporary."""
    m = _TEMP.match(name)
    if m is not None:
        return m["target"] if m["kind"] == "swimold" else None
    m = _LEGACY.match(name)
    return m["target"] if m is not None and m["old"] else None


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def remove_stale_temporaries(root: str | Path, *, owned: bool = False, recursive: bool = True) -> list[Path]:
    """Remove the temporaries of dead writers under ``root``; returns what was removed or put back.

    ``owned``: the caller holds ``root``'s lock (:func:`swim.data.lock.claim`), so no other process writes
    there and temporaries of other hosts, and untagged ones of older swims, are stale too. The previous
    version of a directory whose replacement was killed half way is renamed back when the directory is
    missing (so the last complete checkpoint survives), else removed.
    """
    root = Path(root)
    done: list[Path] = []
    if not root.is_dir():
        return done
    for folder, dirs, files in os.walk(root):
        for name in [*dirs, *files]:
            if not is_temporary(name) or not _writer_dead(name, owned):
                continue
            path = Path(folder) / name
            target = _restores(name)
            if target is not None and not (Path(folder) / target).exists():
                os.replace(path, Path(folder) / target)
            else:
                _remove(path)
            done.append(path)
        dirs[:] = [d for d in dirs if not is_temporary(d)] if recursive else []
    return done


def _disk_full(exc: BaseException, folder: Path) -> bool:
    """Whether ``exc`` (or what caused it) is the file system running out of space."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, OSError) and seen.errno in _FULL:
            return True
        seen = seen.__cause__ or seen.__context__
    try:
        return shutil.disk_usage(folder).free < _MIN_FREE
    except OSError:
        return False


@contextlib.contextmanager
def _reporting_full_disk(path: Path) -> Iterator[None]:
    """Turn a failed write on a full disk into :class:`OutputError` saying so (``path`` is left as it was)."""
    try:
        yield
    except SwimError:
        raise
    except Exception as exc:
        if _disk_full(exc, path.parent):
            raise OutputError(errno.ENOSPC, f"{path}: the disk is full, nothing was written (the previous {path.name}, "
                              "if any, is unchanged); free space and rerun", str(path)) from exc
        raise


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is fsynced and renamed onto ``path``.

    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = path.with_name(temporary_name(path.name))
    os.close(os.open(tmp_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))  # the permissions open() would give
    try:
        with _reporting_full_disk(path):
            yield tmp_path
            with open(tmp_path, "rb+") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_directory(path: str | Path) -> Iterator[Path]:
    """Yield a temporary directory beside ``path``; on success it replaces ``path`` as a whole.

    Used for checkpoints: a crash while writing leaves the previous checkpoint intact (a kill between the
    two renames leaves it as the ``swimold`` temporary, which :func:`remove_stale_temporaries` puts back).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(temporary_name(path.name))
    tmp.mkdir()
    old = path.with_name(temporary_name(path.name, "swimold"))
    try:
        with _reporting_full_disk(path):
            yield tmp
            if path.exists():
                os.replace(path, old)
            os.replace(tmp, path)
        if old.exists():
            shutil.rmtree(old)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def write_with(path: str | Path, writer: Callable[[Path], None]) -> None:
    """Run ``writer(tmp_path)`` and move the result onto ``path`` atomically."""
    with atomic_path(path) as tmp:
        writer(tmp)
