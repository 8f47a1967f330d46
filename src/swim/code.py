"""The fingerprint of the swim code that runs: what a cached stage records beside its settings, so that a rerun after
the code changed says which finished stages an older version made (:class:`swim.eval.stages.StageCache`)."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path


def fingerprint_of(root: Path) -> str:
    """12 hex digits of SHA-256 over every ``.py`` file under ``root`` (relative path and bytes, in path order): the
    same for the same source wherever it lies, another for any change to a file's text or name."""
    digest = hashlib.sha256()
    for path in sorted(Path(root).rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()[:12]


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """:func:`fingerprint_of` the installed ``swim`` package (computed once a process)."""
    return fingerprint_of(Path(__file__).resolve().parent)
