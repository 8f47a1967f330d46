"""R_D inside an agent folder: one task's episodes as one safetensors file of arrays (``<i>.rgb``, ``<i>.depth``,
``<i>.actions``, ``<i>.intrinsics``, ``<i>.extrinsics``) and one JSON file of the rest (robot, task, seed,
success, policy, step outcomes, info), so that nothing in the folder is a pickle or a numpy archive. The fields are
those of an episode record (:func:`swim.data.episodes.episode_fields`), read back through the same checks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np
from safetensors.numpy import load_file, save_file

from swim.data.episodes import Episode, episode_fields, episode_from_fields
from swim.data.npz import DataFormatError
from swim.errors import reason

_ARRAYS = ("rgb", "depth", "actions", "intrinsics", "extrinsics")
_STRINGS = "step_outcomes"  # safetensors holds numbers only: this field goes to the JSON


def write_episodes(stem: Path, episodes: Sequence[Episode]) -> None:
    """``stem.safetensors`` and ``stem.json`` holding ``episodes`` (in a folder being written atomically)."""
    arrays, metas = {}, []
    for i, e in enumerate(episodes):
        fields, meta = episode_fields(e)
        meta[_STRINGS] = fields.pop(_STRINGS).tolist()
        arrays.update({f"{i}.{k}": np.ascontiguousarray(v) for k, v in fields.items()})
        metas.append(meta)
    save_file(arrays, str(stem.with_suffix(".safetensors")))
    stem.with_suffix(".json").write_text(json.dumps({"episodes": metas}, indent=1) + "\n")


def read_episodes(stem: Path) -> list[Episode]:
    """The episodes of :func:`write_episodes`; any damage raises DataFormatError naming the file."""
    where = f"{stem}.safetensors / .json"
    try:
        metas = json.loads(stem.with_suffix(".json").read_text())["episodes"]
        arrays = load_file(str(stem.with_suffix(".safetensors")))
    except Exception as exc:  # json, KeyError, safetensors' own errors: the files are not what write_episodes wrote
        raise DataFormatError(f"{where}: not the episodes of a swim agent folder ({reason(exc)})") from exc
    episodes = []
    for i, meta in enumerate(metas):
        fields = {k: arrays[f"{i}.{k}"] for k in _ARRAYS if f"{i}.{k}" in arrays}
        missing = [k for k in _ARRAYS if k not in fields]
        if missing or _STRINGS not in meta:
            raise DataFormatError(f"{where}: episode {i} lacks {missing or [_STRINGS]}")
        fields[_STRINGS] = np.array(meta.pop(_STRINGS), dtype=np.str_)
        episodes.append(episode_from_fields(fields, meta, f"{where}: episode {i}"))
    return episodes
