import functools
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from swim import actions as A
from swim.camera import Extrinsics, Intrinsics
from swim.data.clips import AffordanceClip, ClipDataset, ClipWriter
from swim.data.episodes import Episode, EpisodeDataset, EpisodeWriter
from swim.data.npz import DataFormatError


def make_episode(seed: int, T: int = 4, size: int = 16) -> Episode:
    rng = np.random.default_rng(seed)
    acts = np.concatenate([A.affordance(A.sample_pixel(rng, 2), np.full(2, 0.8)), A.sample_cartesian(rng, T - 2)])
    return Episode(
        rgb=rng.integers(0, 255, (T + 1, size, size, 3), dtype=np.uint8),
        depth=rng.uniform(0.5, 1.0, (T + 1, size, size)).astype(np.float32),
        actions=acts,
        intrinsics=Intrinsics.from_fovy(45, size, size),
        extrinsics=Extrinsics(np.eye(4)),
        robot="franka", task="cabinet", seed=seed, success=bool(seed % 2),
        step_outcomes=["ok"] * T, policy="random", info={"note": "x"},
    )


def test_episode_round_trip_and_append(tmp_path):
    w = EpisodeWriter(tmp_path / "eps")
    eps = [make_episode(s) for s in range(3)]
    for ep in eps:
        w.append(ep)
    assert len(w) == 3
    ds = EpisodeDataset(tmp_path / "eps")
    assert len(ds) == 3 and ds.meta(1)["seed"] == 1
    back = ds[2]
    np.testing.assert_array_equal(back.rgb, eps[2].rgb)
    np.testing.assert_array_equal(back.actions, eps[2].actions)
    assert back.intrinsics == eps[2].intrinsics and back.success == eps[2].success and back.info == {"note": "x"}
    # a reopened writer continues the numbering (resume after a kill)
    EpisodeWriter(tmp_path / "eps").append(make_episode(9))
    assert len(EpisodeDataset(tmp_path / "eps")) == 4


def test_episode_validation_names_fields():
    ep = make_episode(0)
    with pytest.raises(DataFormatError, match="'rgb'"):
        Episode(**{**ep.__dict__, "rgb": ep.rgb[:-1]})
    bad = ep.actions.copy()
    bad[0, 3] = 2.0
    with pytest.raises(DataFormatError, match="off the image"):
        Episode(**{**ep.__dict__, "actions": bad})


def test_corrupt_and_foreign_files(tmp_path):
    w = EpisodeWriter(tmp_path / "eps")
    path = w.append(make_episode(0))
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(DataFormatError, match="episode_000000.npz"):
        EpisodeDataset(tmp_path / "eps")[0]
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "format.json").write_text(json.dumps({"format": "swim.clips", "version": 1}))
    with pytest.raises(DataFormatError, match="expected 'swim.episodes'"):
        EpisodeDataset(tmp_path / "other")
    (tmp_path / "empty").mkdir()
    EpisodeWriter(tmp_path / "empty")
    with pytest.raises(DataFormatError, match="no episodes"):
        EpisodeDataset(tmp_path / "empty").require_nonempty()


def test_clips_round_trip_sharded(tmp_path):
    rng = np.random.default_rng(0)
    for shard in range(2):
        w = ClipWriter(tmp_path / "clips", shard=shard)
        for i in range(2):
            clip = AffordanceClip(
                clip_id=f"P01_01_{shard}{i}",
                frames=rng.integers(0, 255, (3, 8, 8, 3), dtype=np.uint8),
                contact_points=rng.uniform(0, 1, (4, 2)),
                trajectory=rng.uniform(0, 1, (5, 2)),
                action_pixels=rng.uniform(0, 1, (2, 2)),
                keyframe_index=np.array([1, 10, 20]),
                meta={"verb": "open"},
            )
            w.write(clip)
            assert w.exists(clip.clip_id)
    ds = ClipDataset(tmp_path / "clips")
    assert len(ds) == 4 and ds[3].clip_id == "P01_01_11" and ds[0].meta["verb"] == "open"
    with pytest.raises(DataFormatError, match="action_pixels"):
        AffordanceClip("x", np.zeros((3, 8, 8, 3), np.uint8), np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)), np.arange(3))


@functools.cache
def _flip_scan():
    spec = importlib.util.spec_from_file_location("flip_scan", Path(__file__).parents[1] / "benchmarks" / "flip_scan.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _same(x, y) -> bool:
    """Whether two loaded records hold the same values (benchmarks/flip_scan.py's comparison)."""
    return _flip_scan().same(x, y)


@pytest.mark.parametrize("kind", ["episode", "clip"])
def test_a_flipped_byte_in_an_episode_or_a_clip_is_refused_or_changes_nothing(tmp_path, kind):
    """Episodes and clips are zip records whose every array and the metadata carry a CRC-32: a byte flipped anywhere
    in the file is refused naming the file, or (in zip fields no reader uses, e.g. a timestamp) loads the very same
    values. Every 5th byte of the file is tried."""
    if kind == "episode":
        EpisodeWriter(tmp_path / "d").append(make_episode(3))
        read = lambda: EpisodeDataset(tmp_path / "d")[0]  # noqa: E731
    else:
        ClipWriter(tmp_path / "d", shard=0).write(AffordanceClip(
            "P01_01_0", np.arange(3 * 8 * 8 * 3, dtype=np.uint8).reshape(3, 8, 8, 3), np.full((4, 2), 0.25),
            np.full((5, 2), 0.5), np.full((2, 2), 0.75), np.array([1, 10, 20]), meta={"verb": "open"}))
        read = lambda: ClipDataset(tmp_path / "d")[0]  # noqa: E731
    path = next((tmp_path / "d").rglob("*.npz"))
    original, data = read(), path.read_bytes()
    refused = same = 0
    for pos in range(0, len(data), 5):
        damaged = bytearray(data)
        damaged[pos] ^= 0x10
        path.write_bytes(bytes(damaged))
        try:
            loaded = read()
        except DataFormatError as exc:
            assert str(path) in str(exc) and "\n" not in str(exc), (pos, exc)
            refused += 1
            continue
        assert _same(loaded, original), f"byte {pos} of {len(data)} changed what loads, unnoticed"
        same += 1
    assert refused > 2 * same  # most bytes are data; the rest zip fields such as timestamps
