"""A cache of pipeline stages on disk: a rerun skips finished stages and continues the unfinished one.

Each stage writes into its own folder ``ROOT/<name>/``; when it returns, ``ROOT/<name>/stage.json``
(its key, summary, time, the process's peak memory while it ran and the fingerprint of the code that ran it,
:func:`swim.code.code_fingerprint`) is written atomically. A stage
whose ``stage.json`` holds the same key is not run again; a stage whose key changed (other settings) is refused rather than silently mixed, and
the message says which folder to remove. Configs in a key (:class:`swim.config.Config`) are stored as
their dicts; a field the stored key lacks (a setting added to swim after the stage ran) matches when it
holds its default now, so new settings whose defaults keep the old behaviour do not invalidate old runs. A
finished stage that other code made is kept, not redone (a change of code need not change what a stage makes), but
the run says so in one line per stage and records it (:attr:`StageCache.other_code`); remove its folder to redo it. Stages should themselves resume inside their folder
(checkpoints, episode-by-episode writes), so a crash loses at most the work in flight.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import Any, Callable, Mapping

from swim.atomic import atomic_write_text
from swim.code import code_fingerprint
from swim.errors import SwimError
from swim.machine import PeakMemory
from swim.manifest import ManifestError, check_if_listed, write_manifest

MARKER = "stage.json"


class StageError(SwimError, RuntimeError):
    """A cached stage that does not match the settings of this run."""


class StageCache:
    def __init__(self, root: str | Path, log: Callable[[str], None] = print) -> None:
        self.root = Path(root)  # created with the first stage that runs
        self.log = log
        self.timings: dict[str, float] = {}
        self.memory: dict[str, int] = {}  # bytes: each stage's peak resident memory (swim.machine.PeakMemory)
        #: the cached stages that other code made: name -> that code's fingerprint (None: a stage from before they were kept)
        self.other_code: dict[str, str | None] = {}

    def path(self, name: str) -> Path:
        return self.root / name

    def done(self, name: str) -> dict[str, Any] | None:
        marker = self.path(name) / MARKER
        if not marker.exists():
            return None
        try:
            done = json.loads(marker.read_text())
        except (OSError, ValueError) as exc:
            raise StageError(f"{marker}: unreadable ({exc}); remove {self.path(name)} to redo the stage") from exc
        if not isinstance(done, dict) or not {"key", "summary", "seconds"} <= set(done):
            raise StageError(f"{marker}: not a stage record (needs key, summary, seconds); remove {self.path(name)} to redo the stage")
        return done

    def run(self, name: str, key: Mapping[str, Any], fn: Callable[[Path], Mapping[str, Any] | None]) -> dict[str, Any]:
        """Run ``fn(folder)`` unless stage ``name`` finished with the same ``key``; returns its summary."""
        defaults = _plain(key, defaults=True)
        key = _plain(key)
        prior = self.done(name)
        if prior is not None and not self._intact(name):
            prior = None
        if prior is not None:
            if not _matches(prior["key"], key, defaults):
                raise StageError(
                    f"stage {name!r} in {self.path(name)} was made with other settings "
                    f"({_diff(prior['key'], key)}); remove that folder to redo it, or use another --out"
                )
            self.log(f"[stage] {name}: cached ({prior['seconds']:.1f} s when it ran)")
            made_by = prior.get("code")
            if made_by != code_fingerprint():
                self.other_code[name] = made_by
                self.log(f"[stage] {name}: made by other code ({made_by or 'a version before fingerprints'}, this is "
                         f"{code_fingerprint()}); its results are kept: remove {self.path(name)} to redo it with this code")
            self.timings[name] = float(prior["seconds"])
            if "peak_memory" in prior:  # stages written before it was recorded have none
                self.memory[name] = int(prior["peak_memory"])
            return dict(prior["summary"])
        folder = self.path(name)
        folder.mkdir(parents=True, exist_ok=True)
        self.log(f"[stage] {name}: running")
        start = time.perf_counter()
        with PeakMemory() as memory:
            summary = dict(fn(folder) or {})
        seconds = time.perf_counter() - start
        write_manifest(folder)  # before the marker: a finished stage always has its manifest
        record = {"key": key, "summary": summary, "seconds": seconds, "peak_memory": memory.peak, "code": code_fingerprint()}
        atomic_write_text(folder / MARKER, json.dumps(record, indent=2, sort_keys=True, default=float) + "\n")
        self.timings[name] = seconds
        self.memory[name] = memory.peak
        self.log(f"[stage] {name}: done in {seconds:.1f} s (peak memory {memory.peak / 2**30:.2f} GiB)")
        return summary

    def _intact(self, name: str) -> bool:
        """Whether the finished stage's files still match its manifest; if not, one line says which file, and the
        stage's folder is removed so that it is recomputed (a stage from before manifests passes, noted once)."""
        try:
            check_if_listed(self.path(name))
            return True
        except ManifestError as exc:
            self.log(f"[stage] {name}: recomputing: {exc}")
            self.invalidate(name)
            return False

    def invalidate(self, name: str) -> None:
        """Forget stage ``name`` (its folder is removed)."""
        shutil.rmtree(self.path(name), ignore_errors=True)


def _plain(key: Any, defaults: bool = False) -> Any:
    """``key`` as JSON values, configs as their dicts (``defaults``: what a field missing from a stored key meant,
    the class's :attr:`~swim.config.Config.LEGACY` value or else its default, and everything else as None)."""
    from swim.config import Config

    def missing(x: Config) -> dict[str, Any]:
        d = type(x)().to_dict()
        d.update({f.name: missing(getattr(x, f.name)) for f in dataclasses.fields(x) if isinstance(getattr(x, f.name), Config)})
        return {**d, **json.loads(json.dumps(dict(type(x).LEGACY), default=str))}

    def conv(x: Any) -> Any:
        if isinstance(x, Config):
            return missing(x) if defaults else x.to_dict()
        if isinstance(x, Mapping):
            return {str(k): conv(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [conv(v) for v in x]
        return None if defaults else x

    return json.loads(json.dumps(conv(key), sort_keys=True, default=str))


def _matches(prior: Any, key: Any, defaults: Any) -> bool:
    """Whether a stored key equals ``key``, a field missing from the stored one counting as its default."""
    if isinstance(prior, dict) and isinstance(key, dict):
        if set(prior) - set(key):
            return False
        d = defaults if isinstance(defaults, dict) else {}
        return all(_matches(prior[k], v, d.get(k)) if k in prior else (k in d and d[k] == v) for k, v in key.items())
    return prior == key


def _diff(old: Mapping[str, Any], new: Mapping[str, Any]) -> str:
    keys = sorted(set(old) | set(new))
    changed = [k for k in keys if old.get(k) != new.get(k)]
    return ", ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in changed[:4]) or "different"
