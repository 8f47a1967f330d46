"""A cache of pipeline stages on disk: a rerun skips finished stages and continues the unfinished one.

Each stage writes into its own folder ``ROOT/<name>/``; when it returns, ``ROOT/<name>/stage.json``
(its key, summary and time) is written atomically. A stage whose ``stage.json`` holds the same key is
not run again; a stage whose key changed (other settings) is refused rather than silently mixed, and
the message says which folder to remove. Stages should themselves resume inside their folder
(checkpoints, episode-by-episode writes), so a crash loses at most the work in flight.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any, Callable, Mapping

from swim.data.atomic import atomic_write_text

MARKER = "stage.json"


class StageError(RuntimeError):
    """A cached stage that does not match the settings of this run."""


class StageCache:
    def __init__(self, root: str | Path, log: Callable[[str], None] = print) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.log = log
        self.timings: dict[str, float] = {}

    def path(self, name: str) -> Path:
        return self.root / name

    def done(self, name: str) -> dict[str, Any] | None:
        marker = self.path(name) / MARKER
        return json.loads(marker.read_text()) if marker.exists() else None

    def run(self, name: str, key: Mapping[str, Any], fn: Callable[[Path], Mapping[str, Any] | None]) -> dict[str, Any]:
        """Run ``fn(folder)`` unless stage ``name`` finished with the same ``key``; returns its summary."""
        key = json.loads(json.dumps(key, sort_keys=True, default=str))
        prior = self.done(name)
        if prior is not None:
            if prior["key"] != key:
                raise StageError(
                    f"stage {name!r} in {self.path(name)} was made with other settings "
                    f"({_diff(prior['key'], key)}); remove that folder to redo it, or use another --out"
                )
            self.log(f"[stage] {name}: cached ({prior['seconds']:.1f} s when it ran)")
            self.timings[name] = float(prior["seconds"])
            return dict(prior["summary"])
        folder = self.path(name)
        folder.mkdir(parents=True, exist_ok=True)
        self.log(f"[stage] {name}: running")
        start = time.perf_counter()
        summary = dict(fn(folder) or {})
        seconds = time.perf_counter() - start
        atomic_write_text(folder / MARKER, json.dumps({"key": key, "summary": summary, "seconds": seconds}, indent=2, sort_keys=True, default=float) + "\n")
        self.timings[name] = seconds
        self.log(f"[stage] {name}: done in {seconds:.1f} s")
        return summary

    def invalidate(self, name: str) -> None:
        """Forget stage ``name`` (its folder is removed)."""
        shutil.rmtree(self.path(name), ignore_errors=True)


def _diff(old: Mapping[str, Any], new: Mapping[str, Any]) -> str:
    keys = sorted(set(old) | set(new))
    changed = [k for k in keys if old.get(k) != new.get(k)]
    return ", ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in changed[:4]) or "different"
