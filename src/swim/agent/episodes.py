"""R_D inside an agent folder: one task's episodes as one safetensors file of arrays (``<i>.rgb``, ``<i>.depth``,
``<i>.actions``, ``<i>.intrinsics``, ``<i>.extrinsics``) and one JSON file of the rest (robot, task, seed,
success, policy, step outcomes, info), so that nothing in the folder is a pickle or a numpy archive."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np
from safetensors.numpy import load_file, save_file

from swim.camera import Extrinsics, Intrinsics
from swim.data.episodes import Episode
from swim.data.npz import DataFormatError
from swim.errors import reason

_ARRAYS = ("rgb", "depth", "actions", "intrinsics", "extrinsics")


def write_episodes(stem: Path, episodes: Sequence[Episode]) -> None:
    """``stem.safetensors`` and ``stem.json`` holding ``episodes`` (in a folder being written atomically)."""
    arrays, meta = {}, []
    for i, e in enumerate(episodes):
        e.validate()
        fields = {"rgb": e.rgb, "depth": e.depth.astype(np.float32), "actions": e.actions.astype(np.float32),
                  "intrinsics": e.intrinsics.to_array(), "extrinsics": e.extrinsics.T_base_cam}
        arrays.update({f"{i}.{k}": np.ascontiguousarray(v) for k, v in fields.items()})
        meta.append({"robot": e.robot, "task": e.task, "seed": int(e.seed), "success": bool(e.success), "policy": e.policy,
                     "step_outcomes": list(e.step_outcomes), "info": e.info})
    save_file(arrays, str(stem.with_suffix(".safetensors")))
    stem.with_suffix(".json").write_text(json.dumps({"episodes": meta}, indent=1) + "\n")


def read_episodes(stem: Path) -> list[Episode]:
    """The episodes of :func:`write_episodes`; any damage raises DataFormatError naming the file."""
    try:
        meta = json.loads(stem.with_suffix(".json").read_text())["episodes"]
        arrays = load_file(str(stem.with_suffix(".safetensors")))
    except Exception as exc:
        raise DataFormatError(f"{stem}.safetensors / .json: not the episodes of a swim agent folder ({reason(exc)})") from exc
    episodes = []
    for i, m in enumerate(meta):
        missing = [k for k in _ARRAYS if f"{i}.{k}" not in arrays]
        if missing:
            raise DataFormatError(f"{stem}.safetensors: episode {i} lacks {missing}")
        ep = Episode(rgb=arrays[f"{i}.rgb"], depth=arrays[f"{i}.depth"], actions=arrays[f"{i}.actions"],
                     intrinsics=Intrinsics.from_array(arrays[f"{i}.intrinsics"]), extrinsics=Extrinsics(arrays[f"{i}.extrinsics"]),
                     robot=str(m["robot"]), task=str(m["task"]), seed=int(m["seed"]), success=bool(m["success"]),
                     step_outcomes=[str(s) for s in m["step_outcomes"]], policy=str(m["policy"]), info=dict(m["info"]))
        episodes.append(ep)
    return episodes
