"""sha256 manifests of written folders: ``manifest.json`` lists each file's size and sha256, so that a reader finds a
flipped byte that safetensors (which checks its header only) and numpy would load without a word.

A writer calls :func:`write_manifest` last, inside the folder's atomic write; a reader calls :func:`check_manifest`
before it loads anything. Files beside those listed (a user's notes) are not checked.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

from swim.atomic import atomic_write_text, is_temporary
from swim.errors import SwimError, reason

MANIFEST = "manifest.json"
FIX = "copy the folder again, or rerun the command that wrote it"
_CHUNK = 1 << 20


class ManifestError(SwimError, ValueError):
    """A folder whose files do not match its manifest: missing, truncated or changed since it was written."""


def digest(path: str | Path) -> str:
    """The sha256 of a file's bytes, as hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


def digest_of(paths: list[Path]) -> str:
    """One sha256 over the files' bytes, in the order given."""
    h = hashlib.sha256()
    for path in paths:
        h.update(digest(path).encode())
    return h.hexdigest()


def write_manifest(folder: str | Path) -> dict[str, dict[str, Any]]:
    """Record the size and sha256 of every file under ``folder`` (but temporaries and this manifest itself) in
    ``folder/manifest.json``; returns the entries, by path relative to ``folder``."""
    folder = Path(folder)
    files = {p.relative_to(folder).as_posix(): p for p in sorted(folder.rglob("*"))
             if p.is_file() and p != folder / MANIFEST and not any(is_temporary(q) for q in p.relative_to(folder).parts)}
    entries = {rel: {"size": p.stat().st_size, "sha256": digest(p)} for rel, p in files.items()}
    atomic_write_text(folder / MANIFEST, json.dumps({"files": entries}, indent=1, sort_keys=True) + "\n")
    return entries


def check_manifest(folder: str | Path) -> dict[str, dict[str, Any]]:
    """Raise :class:`ManifestError` naming the first file of ``folder`` that is missing or differs from its manifest
    (size, then sha256); returns the entries."""
    folder = Path(folder)
    path = folder / MANIFEST
    if not path.is_file():
        raise ManifestError(f"{path}: missing; the folder was not written completely, or not by swim: write it again")
    try:
        entries = json.loads(path.read_text()).get("files")
    except (OSError, ValueError, AttributeError) as exc:  # unreadable, not JSON, JSON but no object
        raise ManifestError(f"{path}: not a swim manifest ({reason(exc)}); the folder is damaged: {FIX}") from exc
    if not isinstance(entries, dict) or not all(isinstance(e, dict) and {"size", "sha256"} <= set(e) for e in entries.values()):
        raise ManifestError(f"{path}: not a swim manifest (an object 'files' of size and sha256 per file); the folder "
                            f"is damaged: {FIX}")
    for rel, want in entries.items():
        f = folder / rel
        if not f.is_file():
            raise ManifestError(f"{f}: missing (listed in {MANIFEST}); {FIX}")
        if f.stat().st_size != want["size"]:
            raise ManifestError(f"{f}: {f.stat().st_size} bytes where {MANIFEST} says {want['size']}; it is truncated or "
                                f"changed: {FIX}")
        if digest(f) != want["sha256"]:
            raise ManifestError(f"{f}: its sha256 differs from {MANIFEST}: the file changed after it was written (a "
                                f"flipped byte, an edit); {FIX}")
    return entries


_NOTED: set[Path] = set()


def check_if_listed(folder: str | Path) -> bool:
    """:func:`check_manifest` where ``folder`` has a manifest; where it has none (written before swim recorded them)
    one note on stderr, once per folder, and False."""
    folder = Path(folder)
    if (folder / MANIFEST).is_file():
        check_manifest(folder)
        return True
    if folder.resolve() not in _NOTED:
        _NOTED.add(folder.resolve())
        print(f"note: {folder}: no {MANIFEST} (written before swim recorded its files' sha256); its files are not "
              "checked", file=sys.stderr)
    return False
