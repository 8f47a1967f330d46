"""Import LeRobot datasets (v2.0/v2.1 and v3.0) into robot episodes (:mod:`swim.data.episodes`), and export episodes as v3.0.

So that public robot data, such as the SWIM authors' ``cmu_franka_exploration_dataset`` (64x64 images,
an 8-d ``structured_action``), can be used to fine-tune the world model.

Layouts read (``meta/info.json`` names the version in ``codebase_version``):

* v2.x: ``data/chunk-{c:03d}/episode_{e:06d}.parquet`` (one episode per file),
  ``videos/chunk-{c:03d}/<key>/episode_{e:06d}.mp4``, ``meta/episodes.jsonl`` (index, tasks, length);
* v3.0: ``data/chunk-{c:03d}/file-{f:03d}.parquet`` holding many episodes (column ``episode_index``),
  ``videos/<key>/chunk-{c:03d}/file-{f:03d}.mp4`` with episodes concatenated, and ``meta/episodes/...parquet``
  giving each episode's data file and, per video key, its file and ``from_timestamp``/``to_timestamp``.

Both path templates are taken from ``info.json`` (``data_path``, ``video_path``). Images come from the
parquet (``image`` features: PNG/JPEG bytes) or from mp4 files through PyAV (``video`` features: the frame
nearest each row's ``timestamp``, offset by the episode's ``from_timestamp`` in v3).

Mapping to our episodes:

* a LeRobot episode of n frames becomes n observations and the actions of its first n - 1 frames (the last
  frame's action has no observed outcome);
* actions: the ``action_key`` column (default ``structured_action``) is mapped entry by entry onto our 9-d
  layout by ``action_map`` (``"mode=0,roll=1,u=2,v=3,depth=4,dx=5,dy=6,dz=7"`` by default: the paper's
  a = [m, theta, (p, d), dy] with one rotation angle, our reading of the authors' 8-d layout, which their
  data card does not spell out; check it against the data and override it). Entries not named are 0;
  rotations are snapped to {0, -pi/4, -pi/2} and the number of snapped entries is recorded;
* depth comes from a depth-map image feature (``info.is_depth_map``: a 16-bit PNG in millimetres, as swim's
  export and LeRobot's RealSense recordings write it) and the camera from ``observation.camera.intrinsics`` /
  ``extrinsics`` where the dataset has them; where it does not, depth is a constant placeholder
  (``depth_placeholder`` metres, also the depth of mode-0 actions whose mapped depth is missing or 0), the
  intrinsics a pinhole with ``fovy_deg`` and the extrinsics the identity, each flagged in the episode's
  ``info["placeholders"]``;
* ``task`` from the episode's task string (or the config), ``robot`` from the config, ``success`` False
  (exploration data carries none), ``policy`` ``lerobot:<dataset name>``.

The import resumes: episodes already in the output directory are skipped (checked by their source index).

:func:`export_lerobot` writes swim episodes (simulated or recorded on a robot, :mod:`swim.hardware`) as a v3.0
dataset with images in the parquet, so real data can be shared (``swim data export-lerobot``).
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pyarrow.parquet as pq

from swim import actions as A
from swim.camera import Extrinsics, Intrinsics
from swim.config import Config
from swim.data.episodes import Episode, EpisodeWriter, episode_paths, read_episode
from swim.data.lock import claim
from swim.data.npz import DataFormatError
from swim.errors import library_errors

DEFAULT_ACTION_MAP = "mode=0,roll=1,u=2,v=3,depth=4,dx=5,dy=6,dz=7"


@dataclass(frozen=True)
class LeRobotImportConfig(Config):
    """How a LeRobot dataset maps onto swim episodes (see the module docstring)."""

    #: image feature to read; empty = the only image/video feature, or ``observation.images.image``
    image_key: str = ""
    action_key: str = "structured_action"
    #: ``ours=source_index`` pairs; our names are those of :data:`swim.actions.NAMES`
    action_map: str = DEFAULT_ACTION_MAP
    robot: str = "franka"
    #: task name for every episode; empty = the episode's task string from the dataset
    task: str = ""
    depth_placeholder: float = 1.0
    fovy_deg: float = 60.0
    #: resize images to this square size (0 = keep the dataset's size)
    image_size: int = 0
    #: import at most this many episodes (0 = all)
    max_episodes: int = 0

    def validate(self) -> None:
        self.check(self.robot in A.SPECS, "robot", f"unknown robot; choose one of {sorted(A.SPECS)}")
        self.check(self.depth_placeholder > 0, "depth_placeholder", "must be > 0 metres")
        self.check(0 < self.fovy_deg < 180, "fovy_deg", "must lie in (0, 180) degrees")
        self.check(self.image_size >= 0 and self.max_episodes >= 0, "image_size", "image_size and max_episodes must be >= 0")
        try:
            parse_action_map(self.action_map)
        except DataFormatError as exc:
            self.check(False, "action_map", str(exc))

    @property
    def index_map(self) -> dict[int, int]:
        return parse_action_map(self.action_map)


def parse_action_map(spec: str) -> dict[int, int]:
    """``"mode=0,u=2,..."`` -> {our index: source index}."""
    out: dict[int, int] = {}
    for part in filter(None, (p.strip() for p in spec.split(","))):
        name, sep, idx = part.partition("=")
        if not sep or name.strip() not in A.NAMES or not idx.strip().isdigit():
            raise DataFormatError(
                f"action map entry {part!r}: expected NAME=INDEX with NAME one of {', '.join(A.NAMES)}, "
                f"e.g. {DEFAULT_ACTION_MAP!r}"
            )
        out[A.NAMES.index(name.strip())] = int(idx)
    if A.NAMES.index("mode") not in out:
        raise DataFormatError(f"action map {spec!r} names no source entry for 'mode'")
    return out


# ---- reading the dataset -----------------------------------------------------------------------------------


@dataclass
class SourceEpisode:
    """Where one LeRobot episode lies."""

    index: int
    task: str
    data_file: Path
    video_file: Path | None = None
    from_timestamp: float = 0.0


class LeRobotDataset:
    """A LeRobot dataset root (v2.x or v3.0): metadata, episode list, frames and actions of one episode."""

    def __init__(self, root: str | Path, image_key: str = "") -> None:
        self.root = Path(root)
        info_path = self.root / "meta" / "info.json"
        try:
            self.info = json.loads(info_path.read_text())
        except FileNotFoundError:
            raise DataFormatError(f"{info_path}: not found; --root must be a LeRobot dataset (with meta/info.json)") from None
        except (OSError, ValueError) as exc:  # unreadable, not UTF-8, not JSON
            raise DataFormatError(f"{info_path}: not valid JSON ({exc})") from exc
        if not isinstance(self.info, dict) or not isinstance(self.info.get("features"), (dict, type(None))):
            raise DataFormatError(f"{info_path}: not a LeRobot info.json (an object with a 'features' object)")
        version = str(self.info.get("codebase_version", ""))
        if version.startswith("v2"):
            self.version = 2
        elif version.startswith("v3"):
            self.version = 3
        else:
            raise DataFormatError(f"{info_path}: codebase_version {version!r} not supported; this importer reads v2.0, v2.1 and v3.0")
        for key in ("features", "data_path", "fps"):
            if key not in self.info:
                raise DataFormatError(f"{info_path}: field {key!r} missing")
        self.features: dict[str, Any] = self.info["features"]
        self.fps = float(self.info["fps"])
        self.image_key = self._pick_image_key(image_key, info_path)
        self.image_kind = self.features[self.image_key].get("dtype")

    @property
    def depth_key(self) -> str | None:
        """The depth-map ``image`` feature (``info.is_depth_map``), where the dataset has one."""
        keys = [k for k, f in self.features.items() if f.get("dtype") == "image" and _is_depth(f)]
        return keys[0] if keys else None

    def _pick_image_key(self, key: str, info_path: Path) -> str:
        images = [k for k, f in self.features.items() if f.get("dtype") in ("image", "video") and not _is_depth(f)]
        if key:
            if key not in images:
                raise DataFormatError(f"{info_path}: no image or video feature {key!r}; image features: {images}")
            return key
        if len(images) == 1:
            return images[0]
        if "observation.images.image" in images:
            return "observation.images.image"
        raise DataFormatError(f"{info_path}: image feature is ambiguous ({images}); choose one with --image-key")

    @property
    def name(self) -> str:
        return self.root.name

    def episodes(self) -> list[SourceEpisode]:
        return self._episodes_v2() if self.version == 2 else self._episodes_v3()

    def _video_path(self, **fmt: Any) -> Path:
        template = self.info.get("video_path")
        if not template:
            raise DataFormatError(f"{self.root / 'meta/info.json'}: feature {self.image_key!r} is a video but 'video_path' is missing")
        return self.root / template.format(video_key=self.image_key, **fmt)

    def _episodes_v2(self) -> list[SourceEpisode]:
        chunks = int(self.info.get("chunks_size", 1000))
        meta = self.root / "meta" / "episodes.jsonl"
        rows: list[dict[str, Any]] = []
        if meta.is_file():
            rows = [json.loads(line) for line in meta.read_text().splitlines() if line.strip()]
        else:
            rows = [{"episode_index": int(p.stem.split("_")[-1])} for p in sorted(self.root.glob("data/chunk-*/episode_*.parquet"))]
        out = []
        for row in sorted(rows, key=lambda r: r["episode_index"]):
            e = int(row["episode_index"])
            fmt = {"episode_chunk": e // chunks, "episode_index": e}
            video = self._video_path(**fmt) if self.image_kind == "video" else None
            tasks = row.get("tasks") or [""]
            out.append(SourceEpisode(e, str(tasks[0]), self.root / self.info["data_path"].format(**fmt), video))
        return out

    def _episodes_v3(self) -> list[SourceEpisode]:
        files = sorted((self.root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
        if not files:
            raise DataFormatError(f"{self.root / 'meta/episodes'}: no episode metadata (chunk-XXX/file-XXX.parquet); not a v3.0 dataset?")
        out = []
        for f in files:
            table = pq.read_table(f).to_pylist()
            for row in table:
                need = ["episode_index", "data/chunk_index", "data/file_index"]
                vkey = f"videos/{self.image_key}/"
                if self.image_kind == "video":
                    need += [vkey + "chunk_index", vkey + "file_index", vkey + "from_timestamp"]
                missing = [k for k in need if k not in row]
                if missing:
                    raise DataFormatError(f"{f}: column(s) {missing} missing; present: {sorted(row)}")
                data = self.root / self.info["data_path"].format(chunk_index=row["data/chunk_index"], file_index=row["data/file_index"])
                video, start = None, 0.0
                if self.image_kind == "video":
                    video = self._video_path(chunk_index=row[vkey + "chunk_index"], file_index=row[vkey + "file_index"])
                    start = float(row[vkey + "from_timestamp"])
                tasks = row.get("tasks") or [""]
                out.append(SourceEpisode(int(row["episode_index"]), str(tasks[0]), data, video, start))
        return sorted(out, key=lambda s: s.index)

    def read_rows(self, ep: SourceEpisode, columns: list[str]) -> dict[str, list[Any]]:
        """The episode's rows (sorted by frame_index) for ``columns``; errors name the file and the column."""
        if not ep.data_file.is_file():
            raise DataFormatError(f"{ep.data_file}: data file of episode {ep.index} not found")
        schema = pq.read_schema(ep.data_file)
        wanted = list(dict.fromkeys(columns + ["frame_index"] + (["episode_index"] if self.version == 3 else [])))
        missing = [c for c in wanted if c not in schema.names]
        if missing:
            raise DataFormatError(
                f"{ep.data_file}: column {missing[0]!r} missing (episode {ep.index}); columns present: {schema.names}. "
                "Pick others with --action-key / --image-key."
            )
        filters = [("episode_index", "=", ep.index)] if self.version == 3 else None
        table = pq.read_table(ep.data_file, columns=wanted, filters=filters).sort_by("frame_index")
        if table.num_rows < 2:
            raise DataFormatError(f"{ep.data_file}: episode {ep.index} has {table.num_rows} frame(s); at least 2 are needed")
        return table.to_pydict()

    def frames(self, ep: SourceEpisode, rows: dict[str, list[Any]]) -> np.ndarray:
        """(n, H, W, 3) uint8 frames of the episode's rows."""
        if self.image_kind == "image":
            return np.stack([decode_image(v, f"{ep.data_file}: {self.image_key}[{i}]") for i, v in enumerate(rows[self.image_key])])
        if "timestamp" not in rows:
            raise DataFormatError(f"{ep.data_file}: column 'timestamp' missing; video frames are found by timestamp")
        assert ep.video_file is not None
        times = ep.from_timestamp + np.asarray(rows["timestamp"], dtype=np.float64)
        return read_video_frames(ep.video_file, times, tolerance=0.5 / self.fps)


def _is_depth(feature: dict[str, Any]) -> bool:
    info = feature.get("info") or {}
    return bool(info.get("is_depth_map") or info.get("video.is_depth_map"))


def decode_image(value: Any, where: str) -> np.ndarray:
    """A LeRobot ``image`` cell ({'bytes': PNG/JPEG, 'path': ...} or raw bytes) -> (H, W, 3) uint8."""
    from PIL import Image

    data = value.get("bytes") if isinstance(value, dict) else value
    if not isinstance(data, (bytes, bytearray)) or not data:
        raise DataFormatError(f"{where}: no embedded image bytes (got {type(data).__name__}); images stored by path are not supported")
    try:
        with Image.open(io.BytesIO(data)) as img:
            return np.asarray(img.convert("RGB"), dtype=np.uint8)
    except Exception as exc:  # PIL raises many types for bad data
        raise DataFormatError(f"{where}: cannot decode image ({exc})") from exc


def read_video_frames(path: Path, times: np.ndarray, tolerance: float) -> np.ndarray:
    """Frames (len(times), H, W, 3) uint8 of ``path`` nearest to ``times`` (s); each must lie within ``tolerance``."""
    import av

    if not path.is_file():
        raise DataFormatError(f"{path}: video file not found")
    start, end = float(times.min()), float(times.max())
    got_t, got_f = [], []
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            if start > 0 and stream.time_base is not None:
                container.seek(int(max(start - 1.0, 0) / stream.time_base), stream=stream, backward=True)
            for frame in container.decode(stream):
                t = float(frame.time) if frame.time is not None else math.nan
                if t > end + tolerance:
                    break
                if t >= start - tolerance:
                    got_t.append(t)
                    got_f.append(frame.to_ndarray(format="rgb24"))
    except av.error.FFmpegError as exc:
        raise DataFormatError(f"{path}: cannot decode video ({exc})") from exc
    if not got_f:
        raise DataFormatError(f"{path}: no frames between {start:.3f} s and {end:.3f} s")
    tt = np.asarray(got_t)
    nearest = np.abs(tt[None, :] - times[:, None]).argmin(axis=1)
    off = np.abs(tt[nearest] - times)
    if off.max() > tolerance:
        i = int(off.argmax())
        raise DataFormatError(f"{path}: no frame within {tolerance:.3f} s of t = {times[i]:.3f} s (nearest {tt[nearest[i]]:.3f} s)")
    return np.stack([got_f[j] for j in nearest])


# ---- mapping to swim episodes ------------------------------------------------------------------------------


def map_actions(raw: np.ndarray, cfg: LeRobotImportConfig, where: str) -> tuple[np.ndarray, int]:
    """(T, S) source actions -> (T, 9) canonical swim actions and the number of rotations snapped."""
    if raw.ndim != 2:
        raise DataFormatError(f"{where}: actions of shape {raw.shape}; expected one vector per frame")
    index = cfg.index_map
    too_big = {A.NAMES[k]: s for k, s in index.items() if s >= raw.shape[1]}
    if too_big:
        raise DataFormatError(f"{where}: action map {cfg.action_map!r} reads entries {too_big} but the actions have {raw.shape[1]}")
    out = np.zeros((raw.shape[0], A.DIM), dtype=np.float32)
    for ours, src in index.items():
        out[:, ours] = raw[:, src]
    mode = out[:, A.MODE_COLUMN]
    if not np.all(np.isin(mode, A.MODES)):
        bad = sorted(set(np.unique(mode).tolist()) - set(A.MODES))
        raise DataFormatError(f"{where}: mode entry (source index {index[A.MODE_COLUMN]}) holds {bad[:5]}; modes must be 0 or 1. Fix --action-map")
    aff = mode == A.MODE_AFFORDANCE
    values = np.asarray(A.ROTATION_VALUES, dtype=np.float32)
    rot = out[:, A.ROTATION]
    snapped = values[np.abs(rot[..., None] - values).argmin(-1)]
    n_snapped = int((np.abs(snapped - rot) > 1e-4)[aff].sum())
    out[:, A.ROTATION] = snapped
    out[aff & (out[:, A.DEPTH_COLUMN] <= 0), A.DEPTH_COLUMN] = cfg.depth_placeholder
    pix = out[aff, A.PIXEL]
    if pix.size and (pix.min() < -1e-3 or pix.max() > 1 + 1e-3):
        raise DataFormatError(
            f"{where}: pixel entries span {pix.min():.3f}..{pix.max():.3f}; normalised pixels lie in 0..1. "
            "Check --action-map (are u, v at other indices, or in pixel units?)"
        )
    out[:, A.PIXEL] = out[:, A.PIXEL].clip(0, 1)
    out = A.canonicalize(out, A.spec_for(cfg.robot))
    return out, n_snapped


def episode_actions(rows: dict[str, list[Any]], ep: SourceEpisode, cfg: LeRobotImportConfig) -> tuple[np.ndarray, int]:
    """The episode's actions (one per frame but the last) mapped to swim's layout, and the rotations snapped."""
    raw = np.asarray([np.asarray(a, dtype=np.float32).reshape(-1) for a in rows[cfg.action_key]])
    return map_actions(raw[:-1], cfg, f"{ep.data_file}: episode {ep.index}, column {cfg.action_key!r}")


def check_sources(ds: LeRobotDataset, sources: list[SourceEpisode], cfg: LeRobotImportConfig) -> None:
    """Read every episode's actions and open its video (container and stream headers, no decoding), before an
    import writes anything."""
    import av

    videos = set()
    for ep in sources:
        with library_errors(DataFormatError, ep.data_file):
            episode_actions(ds.read_rows(ep, [cfg.action_key]), ep, cfg)
        if ep.video_file is not None and not ep.video_file.is_file():
            raise DataFormatError(f"{ep.video_file}: video file of episode {ep.index} not found")
        videos.add(ep.video_file)
    for video in sorted(v for v in videos if v is not None):
        with library_errors(DataFormatError, video, "the video is damaged or truncated"):
            with av.open(str(video)) as container:
                if not container.streams.video:
                    raise DataFormatError(f"{video}: holds no video stream")


def to_episode(ds: LeRobotDataset, ep: SourceEpisode, cfg: LeRobotImportConfig) -> Episode:
    """One LeRobot episode as a swim :class:`Episode` (placeholders flagged in ``info``)."""
    camera = [k for k in (ds.depth_key, INTRINSICS_KEY, EXTRINSICS_KEY) if k in ds.features]
    rows = ds.read_rows(ep, [ds.image_key if ds.image_kind == "image" else "timestamp", cfg.action_key, *camera])
    rgb = ds.frames(ep, rows)
    depth = (np.stack([decode_depth(v, f"{ep.data_file}: {ds.depth_key}[{i}]") for i, v in enumerate(rows[ds.depth_key])])
             if ds.depth_key in camera else np.full(rgb.shape[:3], cfg.depth_placeholder, dtype=np.float32))
    if depth.shape != rgb.shape[:3]:
        raise DataFormatError(f"{ep.data_file}: depth maps of {depth.shape[1:]} beside images of {rgb.shape[1:3]}")
    if cfg.image_size:
        from PIL import Image

        size = (cfg.image_size, cfg.image_size)
        rgb = np.stack([np.asarray(Image.fromarray(f).resize(size, Image.BILINEAR)) for f in rgb])
        depth = np.stack([np.asarray(Image.fromarray(d).resize(size, Image.NEAREST)) for d in depth])
    actions, n_snapped = episode_actions(rows, ep, cfg)
    H, W = rgb.shape[1:3]
    with library_errors(DataFormatError, ep.data_file, f"the columns {INTRINSICS_KEY} / {EXTRINSICS_KEY} are damaged"):
        intrinsics = (Intrinsics.from_array(np.asarray(rows[INTRINSICS_KEY][0], np.float64)).scaled(W, H)
                      if INTRINSICS_KEY in camera else Intrinsics.from_fovy(cfg.fovy_deg, W, H))
        extrinsics = Extrinsics(np.asarray(rows[EXTRINSICS_KEY][0], np.float64).reshape(4, 4)) if EXTRINSICS_KEY in camera \
            else Extrinsics(np.eye(4))
    placeholders = {"depth": cfg.depth_placeholder, "intrinsics_fovy_deg": cfg.fovy_deg, "extrinsics": "identity"}
    for name, key in (("depth", ds.depth_key), ("intrinsics_fovy_deg", INTRINSICS_KEY), ("extrinsics", EXTRINSICS_KEY)):
        if key in camera:
            placeholders.pop(name)
    info = {
        "source": {"dataset": ds.name, "root": str(ds.root), "episode_index": ep.index, "format": ds.info.get("codebase_version")},
        "placeholders": placeholders,
        "action_map": cfg.action_map,
        "action_key": cfg.action_key,
        "rotations_snapped": n_snapped,
    }
    return Episode(
        rgb=rgb.astype(np.uint8),
        depth=depth.astype(np.float32),
        actions=actions,
        intrinsics=intrinsics,
        extrinsics=extrinsics,
        robot=cfg.robot,
        task=cfg.task or ep.task or ds.name,
        seed=ep.index,
        success=False,
        step_outcomes=["ok"] * actions.shape[0],
        policy=f"lerobot:{ds.name}",
        info=info,
    )


def iter_import(root: str | Path, out: str | Path, cfg: LeRobotImportConfig) -> Iterator[Path]:
    """Import episodes of ``root`` into ``out`` one at a time (yields each record's path); resumes.

    The metadata, every episode's actions and the presence of its video are checked before ``out`` is touched;
    a frame that fails to decode later stops the import after the whole episodes before it (a rerun keeps them)."""
    with library_errors(DataFormatError, Path(root) / "meta", "not a LeRobot dataset as LeRobot writes it"):
        ds = LeRobotDataset(root, cfg.image_key)
        sources = ds.episodes()
    if cfg.max_episodes:
        sources = sources[: cfg.max_episodes]
    if not sources:
        raise DataFormatError(f"{root}: the dataset lists no episodes")
    existing = episode_paths(out)
    done = len(existing)
    if done:
        last = read_episode(existing[-1]).info.get("source", {})
        if done > len(sources) or last.get("episode_index") != sources[done - 1].index or last.get("dataset") != ds.name:
            raise DataFormatError(
                f"{out}: holds {done} episodes that are not the first {done} of {root}; import into an empty directory"
            )
    check_sources(ds, sources[done:], cfg)
    with claim(out, "swim data import-lerobot"):
        writer = EpisodeWriter(out)
        for ep in sources[done:]:
            with library_errors(DataFormatError, ep.video_file or ep.data_file):
                episode = to_episode(ds, ep, cfg)
            yield writer.append(episode)


def import_lerobot(root: str | Path, out: str | Path, cfg: LeRobotImportConfig | None = None) -> list[Path]:
    """Import a whole LeRobot dataset; returns the paths of the records written in this call."""
    return list(iter_import(root, out, cfg or LeRobotImportConfig()))


# ---- export ----------------------------------------------------------------------------------------------
#: the v3.0 paths the export writes (one data file, one episodes-metadata file: enough for the data sets swim makes)
EXPORT_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EXPORT_IMAGE_KEY = "observation.images.image"
#: depth as LeRobot keeps depth maps: a uint16 PNG image feature in millimetres, flagged ``info.is_depth_map``
DEPTH_KEY = "observation.images.depth"
DEPTH_SCALE = 1000.0  # stored units per metre
#: the camera of every frame: fx, fy, cx, cy, width, height (:class:`~swim.camera.Intrinsics`) and T_base_cam row-major
INTRINSICS_KEY = "observation.camera.intrinsics"
EXTRINSICS_KEY = "observation.camera.extrinsics"


def depth_png(depth: np.ndarray) -> bytes:
    """(H, W) metres -> a 16-bit PNG in millimetres (LeRobot's depth maps); beyond 65.535 m is clipped."""
    from PIL import Image

    buf = io.BytesIO()
    mm = np.clip(np.round(np.asarray(depth, np.float64) * DEPTH_SCALE), 0, 65535).astype(np.uint16)
    Image.fromarray(mm).save(buf, format="PNG")
    return buf.getvalue()


def decode_depth(value: Any, where: str) -> np.ndarray:
    """A LeRobot depth-map ``image`` cell (16-bit PNG, millimetres) -> (H, W) float32 metres."""
    from PIL import Image

    data = value.get("bytes") if isinstance(value, dict) else value
    try:
        with Image.open(io.BytesIO(data)) as img:
            mm = np.asarray(img, dtype=np.float64)
    except Exception as exc:  # PIL raises many types for bad data
        raise DataFormatError(f"{where}: cannot decode the depth map ({exc})") from exc
    if mm.ndim != 2:
        raise DataFormatError(f"{where}: a depth map of shape {mm.shape}, expected (H, W) 16-bit")
    return (mm / DEPTH_SCALE).astype(np.float32)


def tasks_table(tasks: list[str]) -> Any:
    """``meta/tasks.parquet`` as LeRobot writes it with pandas: the task strings are the table's index (stored as
    ``__index_level_0__`` with pandas' schema metadata), ``task_index`` its one column, so that a reader with pandas
    (the lerobot library) looks a frame's task up by index and gets its string, not its number."""
    import pyarrow as pa

    index = "__index_level_0__"
    meta = {"index_columns": [index],
            "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
                                "metadata": {"encoding": "UTF-8"}}],
            "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
                         "metadata": None},
                        {"name": None, "field_name": index, "pandas_type": "unicode", "numpy_type": "object", "metadata": None}],
            "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.3"}
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), index: pa.array(tasks, pa.string())})
    return table.replace_schema_metadata({b"pandas": json.dumps(meta).encode()})


def export_lerobot(episodes: list[Episode], out: str | Path, fps: float = 10.0, name: str = "") -> Path:
    """Write ``episodes`` as a LeRobot v3.0 dataset in ``out`` (which must not exist yet); returns ``out``.

    Per frame: ``observation.images.image`` (PNG bytes), ``observation.images.depth`` (16-bit PNG, millimetres,
    flagged as a depth map), ``observation.camera.intrinsics`` (6,) and ``observation.camera.extrinsics`` (16,)
    float64, ``action`` (9,) float32 in swim's layout (:data:`swim.actions.NAMES`; the last frame of an episode,
    which has no action, gets a zero Cartesian delta), ``timestamp`` (frame / ``fps``), ``frame_index``,
    ``episode_index``, ``index``, ``task_index``; ``meta/tasks.parquet`` keeps the task strings as its index, as
    LeRobot does. Step outcomes stay in the swim episodes. Read back with ``swim data import-lerobot --action-key
    action --action-map mode=0,roll=1,pitch=2,u=3,v=4,depth=5,dx=6,dy=7,dz=8``; the lerobot library reads it too
    (``tests/test_lerobot_library.py``)."""
    import pyarrow as pa
    from PIL import Image

    from swim.atomic import atomic_directory

    if not episodes:
        raise DataFormatError("export-lerobot: no episodes to export")
    out = Path(out)
    if out.exists():
        raise DataFormatError(f"{out}: exists; export into a new directory")
    H, W = episodes[0].rgb.shape[1:3]
    if any(e.rgb.shape[1:3] != (H, W) for e in episodes):
        raise DataFormatError("export-lerobot: the episodes' images differ in size; export one size at a time")
    tasks = sorted({e.task for e in episodes})
    rows: dict[str, list[Any]] = {k: [] for k in (EXPORT_IMAGE_KEY, DEPTH_KEY, INTRINSICS_KEY, EXTRINSICS_KEY, "action",
                                                  "timestamp", "frame_index", "episode_index", "index", "task_index")}
    meta: dict[str, list[Any]] = {k: [] for k in ("episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
                                                  "dataset_from_index", "dataset_to_index", "meta/episodes/chunk_index",
                                                  "meta/episodes/file_index")}
    for e_idx, ep in enumerate(episodes):
        n = ep.rgb.shape[0]
        acts = np.concatenate([ep.actions, A.cartesian(np.zeros(3))[None]]).astype(np.float32)
        start = len(rows["index"])
        for f in range(n):
            buf = io.BytesIO()
            Image.fromarray(ep.rgb[f]).save(buf, format="PNG")
            rows[EXPORT_IMAGE_KEY].append({"bytes": buf.getvalue(), "path": None})
            rows[DEPTH_KEY].append({"bytes": depth_png(ep.depth[f]), "path": None})
            rows[INTRINSICS_KEY].append(ep.intrinsics.to_array().tolist())
            rows[EXTRINSICS_KEY].append(ep.extrinsics.T_base_cam.reshape(16).tolist())
            rows["action"].append(acts[f].tolist())
            rows["timestamp"].append(float(f / fps))
            rows["frame_index"].append(f)
            rows["episode_index"].append(e_idx)
            rows["index"].append(start + f)
            rows["task_index"].append(tasks.index(ep.task))
        for k, v in (("episode_index", e_idx), ("tasks", [ep.task]), ("length", n), ("data/chunk_index", 0), ("data/file_index", 0),
                     ("dataset_from_index", start), ("dataset_to_index", start + n), ("meta/episodes/chunk_index", 0),
                     ("meta/episodes/file_index", 0)):
            meta[k].append(v)
    actions = np.asarray(rows["action"], dtype=np.float32)
    pixels = np.concatenate([e.rgb.reshape(-1, 3) for e in episodes]).astype(np.float64) / 255.0
    scalar = {"dtype": "int64", "shape": [1], "names": None}
    info = {
        "codebase_version": "v3.0", "robot_type": episodes[0].robot, "fps": float(fps),
        "total_episodes": len(episodes), "total_frames": len(rows["index"]), "total_tasks": len(tasks),
        "chunks_size": 1000, "data_files_size_in_mb": 100, "video_files_size_in_mb": 500,
        "splits": {"train": f"0:{len(episodes)}"}, "data_path": EXPORT_DATA_PATH, "video_path": None,
        "features": {
            EXPORT_IMAGE_KEY: {"dtype": "image", "shape": [int(H), int(W), 3], "names": ["height", "width", "channels"]},
            DEPTH_KEY: {"dtype": "image", "shape": [int(H), int(W), 1], "names": ["height", "width", "channels"],
                        "info": {"is_depth_map": True, "depth_unit": "mm"}},
            INTRINSICS_KEY: {"dtype": "float64", "shape": [6], "names": ["fx", "fy", "cx", "cy", "width", "height"]},
            EXTRINSICS_KEY: {"dtype": "float64", "shape": [16], "names": [f"T_base_cam_{i}{j}" for i in range(4) for j in range(4)]},
            "action": {"dtype": "float32", "shape": [A.DIM], "names": list(A.NAMES)},
            "timestamp": {"dtype": "float32", "shape": [1], "names": None},
            "frame_index": scalar, "episode_index": scalar, "index": scalar, "task_index": scalar,
        },
        "swim": {"exported_by": "swim data export-lerobot", "name": name, "action_layout": "swim.actions (9-d hybrid action)"},
    }
    stats = {
        "action": {"mean": actions.mean(0).tolist(), "std": actions.std(0).tolist(), "min": actions.min(0).tolist(),
                   "max": actions.max(0).tolist(), "count": [len(actions)]},
        EXPORT_IMAGE_KEY: {k: np.asarray(v).reshape(3, 1, 1).tolist() for k, v in (
            ("mean", pixels.mean(0)), ("std", pixels.std(0)), ("min", pixels.min(0)), ("max", pixels.max(0)))} | {"count": [len(pixels) // (H * W)]},
    }
    with atomic_directory(out) as tmp:
        (tmp / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
        (tmp / "data" / "chunk-000").mkdir(parents=True)
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=2))
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=2))
        pq.write_table(tasks_table(tasks), tmp / "meta" / "tasks.parquet")
        pq.write_table(pa.table(meta), tmp / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
        pq.write_table(pa.table(rows), tmp / EXPORT_DATA_PATH.format(chunk_index=0, file_index=0))
    return out
