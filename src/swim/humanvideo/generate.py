"""Write a synthetic egocentric human-video set in the EPIC-KITCHENS-100 layout (see docs/humanvideo.md).

:func:`generate` splits ``clips`` annotated segments into videos of ``clips_per_video`` segments, groups
videos by participant (one kitchen and one person each), and renders each video with :func:`render_video`.
Every video is written to temporaries and renamed into place, and its completion marker is written last,
so an interrupted run resumes where it stopped; the CSV is rewritten from the markers at the end.
Same seed and config, byte-identical output.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from swim.camera import Extrinsics, Intrinsics, project
from swim.atomic import atomic_directory, atomic_write_text
from swim.data.lock import claim
from swim.data.npz import DataFormatError, read_json_object
from swim.errors import SwimError, library_errors
from swim.video.detections import detections_path, write_video_detections
from swim.humanvideo import epic
from swim.humanvideo.config import HumanVideoConfig
from swim.humanvideo.detector import NoisyDetector, SegmentationLabels
from swim.humanvideo.hand import HandStyle
from swim.humanvideo.kitchen import sample_kitchen
from swim.humanvideo.motion import SegmentTruth, choose_targets, perform
from swim.humanvideo.scene import CAMERA, Pose, Scene
from swim.progress import progress_bar

FORMAT = "swim.humanvideo"
VERSION = 1
MARKERS = ".humanvideo"  # per-video completion markers (with that video's CSV rows)


class GenerationError(SwimError, ValueError):
    """The output folder cannot take this generation (another seed or config was written there)."""


@dataclass(frozen=True)
class VideoSpec:
    """One video to render: its participant, its index, and the global indices of its segments."""

    participant: int
    video: int  # index within the participant
    index: int  # global video index
    clips: tuple[int, ...]

    @property
    def video_id(self) -> str:
        return epic.video_id(self.participant, self.video)


def plan(clips: int, cfg: HumanVideoConfig) -> list[VideoSpec]:
    """Videos of ``cfg.clips_per_video`` segments (the last may be shorter), ``videos_per_participant`` per person."""
    specs, start, i = [], 0, 0
    while start < clips:
        n = min(cfg.clips_per_video, clips - start)
        p, v = divmod(i, cfg.videos_per_participant)
        specs.append(VideoSpec(p, v, i, tuple(range(start, start + n))))
        start, i = start + n, i + 1
    return specs


def no_grasp(clip: int, fraction: float) -> bool:
    """Whether global clip ``clip`` is a reach-without-touch clip: exactly ``fraction`` of any prefix, spread evenly."""
    return int((clip + 1) * fraction) > int(clip * fraction)


def intrinsics(cfg: HumanVideoConfig) -> Intrinsics:
    return Intrinsics.from_fovy(cfg.fovy, cfg.width, cfg.height)


def project_points(points: np.ndarray, camera: Pose, intr: Intrinsics) -> np.ndarray:
    """World points (N, 3) -> normalised pixels (N, 2) seen from ``camera`` (OpenCV axes)."""
    uv, _ = project(np.asarray(points, np.float64).reshape(-1, 3), intr, Extrinsics(_pose_matrix(camera)))
    return uv


def in_front(point: np.ndarray, camera: Pose) -> bool:
    """Whether a world point (3,) lies in front of ``camera``'s image plane (OpenCV axes: +z forward)."""
    return bool(camera.inverse_apply(point)[2] > 0)


def truth_record(seg: SegmentTruth, vid: str, cfg: HumanVideoConfig) -> dict:
    """The ground-truth JSON of one segment (format in docs/humanvideo.md)."""
    intr = intrinsics(cfg)
    grasped = seg.grasped and seg.contact_frame is not None
    cam = seg.camera_start
    assert cam is not None
    contact = project_points(np.asarray(seg.contact_world), cam, intr).tolist() if grasped else []
    at_contact = project_points(np.asarray(seg.contact_world), seg.camera_contact, intr).tolist() if grasped else []
    path = []
    if grasped:
        # a hand pulled back past the start camera's plane has no pixel there: those frames are left out of the path
        world = [(f, p) for f, p in seg.hand_path_world() if in_front(p, cam)]
        frames = [f for f, _ in world]
        uv = project_points(np.asarray([p for _, p in world]), cam, intr) if world else []
        path = [[int(f), float(u), float(v)] for f, (u, v) in zip(frames, uv)]
    return {
        "narration_id": f"{vid}_{seg.index}", "video_id": vid,
        "start_frame": seg.start_frame, "stop_frame": seg.stop_frame,
        "grasp": bool(grasped), "contact_frame": seg.contact_frame,
        "contact_points": [[float(u), float(v)] for u, v in contact],
        "grasp_point": [float(x) for x in np.mean(contact, axis=0)] if contact else None,
        "contact_points_at_contact_frame": [[float(u), float(v)] for u, v in at_contact],
        "hand_path": path, "object": seg.noun, "verb": seg.verb, "kind": seg.graspable.kind,
        "image_size": [cfg.width, cfg.height],
        "contact_points_world": [[float(x) for x in p] for p in seg.contact_world] if grasped else [],
        "camera_start": _pose_matrix(cam).tolist(),
        "intrinsics": intr.to_array().tolist(),
    }


def _pose_matrix(pose: Pose) -> np.ndarray:
    """(4, 4) T_world_cam with OpenCV camera axes."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = pose.rot, pose.pos
    return T


def build_scene(spec: VideoSpec, cfg: HumanVideoConfig, seed: int) -> tuple[Scene, np.random.Generator]:
    """The participant's kitchen and hand (same for all their videos), with this video's lighting."""
    krng = np.random.default_rng([seed, 0, spec.participant])
    kitchen = sample_kitchen(krng)
    style = HandStyle.sample(krng, cfg.left_hand_fraction)
    scene = Scene(kitchen, style)
    vrng = np.random.default_rng([seed, 1, spec.index])
    scene.model.cam_fovy[:] = cfg.fovy
    scene.model.light_diffuse[:] *= vrng.uniform(0.75, 1.25, (scene.model.nlight, 1))
    return scene, vrng


def render_video(out: Path, spec: VideoSpec, cfg: HumanVideoConfig, seed: int, on_clip=None) -> list[dict[str, str]]:
    """Render one video and write its frames, detections and truth; returns its CSV rows."""
    from swim.sim.rendering import Renderer

    vid = spec.video_id
    scene, rng = build_scene(spec, cfg, seed)
    targets = choose_targets(scene, rng, len(spec.clips))
    segments = [SegmentTruth(k, g, not no_grasp(c, cfg.no_grasp_fraction)) for k, (g, c) in enumerate(zip(targets, spec.clips))]
    detector = NoisyDetector(SegmentationLabels(scene), cfg.noise, scene.style.side, np.random.default_rng([seed, 2, spec.index]))
    s = cfg.segmentation_scale
    rgb_r = Renderer(scene.model, cfg.height, cfg.width)
    seg_r = Renderer(scene.model, max(8, cfg.height // s), max(8, cfg.width // s))
    frames = []
    try:
        with atomic_directory(epic.frames_dir(out, vid)) as tmp:  # a killed render leaves a recognisable temporary
            for state in perform(scene, rng, cfg, segments):
                rgb = rgb_r.rgb(scene.data, CAMERA)
                ok, jpg = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality])
                if not ok:
                    raise RuntimeError(f"{vid}: JPEG encoding failed at frame {state.frame}")
                (tmp / epic.frame_name(state.frame)).write_bytes(jpg.tobytes())
                labels = detector.map.labels(seg_r.segmentation(scene.data, CAMERA))
                frames.append(detector.detect(vid, state, labels))
                if on_clip is not None and state.segment is not None and state.frame == segments[state.segment].stop_frame:
                    on_clip()
    finally:
        rgb_r.close()
        seg_r.close()
    write_video_detections(detections_path(out / "hand-objects", vid), vid, frames)
    rows = []
    for seg in segments:
        rec = truth_record(seg, vid, cfg)
        atomic_write_text(out / "truth" / f"{rec['narration_id']}.json", json.dumps(rec, indent=1) + "\n")
        rows.append(epic.row(vid, seg.index, seg.start_frame, seg.stop_frame, cfg.fps, seg.verb, seg.noun))
    atomic_write_text(out / MARKERS / f"{vid}.json", json.dumps({"video_id": vid, "frames": len(frames), "rows": rows}) + "\n")
    return rows


def _manifest(clips: int, seed: int, cfg: HumanVideoConfig) -> dict:
    return {"format": FORMAT, "version": VERSION, "clips": clips, "seed": seed, "config": cfg.to_dict()}


def _check_manifest(out: Path, manifest: dict) -> None:
    path = out / "generator.json"
    if not path.exists():
        return
    try:
        old = read_json_object(path)
    except DataFormatError as exc:
        raise GenerationError(f"{exc}; delete it or choose another --out") from exc
    for key in ("format", "version", "seed", "clips", "config"):
        if old.get(key) != manifest[key]:
            raise GenerationError(
                f"{path}: field {key!r} is {old.get(key)!r} but this run has {manifest[key]!r}; resuming needs the same "
                "--clips, --seed and config: rerun with those, or choose another --out"
            )


def _worker(args: tuple) -> list[dict[str, str]]:
    out, spec, cfg_dict, seed = args
    return render_video(Path(out), spec, HumanVideoConfig.from_dict(cfg_dict), seed)


def generate(out: str | Path, clips: int, seed: int, config: HumanVideoConfig | None = None, workers: int = 1) -> dict:
    """Write ``clips`` annotated segments to ``out`` (EPIC-KITCHENS-100 layout); returns a summary dict.

    Resumes: videos whose marker exists are kept. ``workers`` > 1 renders videos in parallel processes, at most one
    per video left to render (each video from its own seed: the same frames however many render them).
    """
    cfg = config or HumanVideoConfig()
    if clips < 1:
        raise GenerationError(f"clips = {clips}: must be >= 1")
    if workers < 1:
        raise GenerationError(f"workers = {workers}: must be >= 1")
    out = Path(out)
    manifest = _manifest(clips, seed, cfg)
    _check_manifest(out, manifest)
    with claim(out, "swim humanvideo generate"):
        atomic_write_text(out / "generator.json", json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        specs = plan(clips, cfg)
        todo = [s for s in specs if not (out / MARKERS / f"{s.video_id}.json").exists()]
        with progress_bar() as bar:
            task = bar.add_task("humanvideo", total=clips, completed=clips - sum(len(s.clips) for s in todo), status="clips")
            if min(workers, len(todo)) <= 1:
                for spec in todo:
                    render_video(out, spec, cfg, seed, on_clip=lambda: bar.advance(task))
            else:
                ctx = multiprocessing.get_context("spawn")
                with cf.ProcessPoolExecutor(min(workers, len(todo)), mp_context=ctx) as pool:
                    futures = {pool.submit(_worker, (str(out), s, cfg.to_dict(), seed)): s for s in todo}
                    for fut in cf.as_completed(futures):
                        fut.result()
                        bar.advance(task, len(futures[fut].clips))
        rows = []
        frames = 0
        for spec in specs:
            marker_file = out / MARKERS / f"{spec.video_id}.json"
            with library_errors(GenerationError, marker_file, "delete it to render that video again"):
                marker = json.loads(marker_file.read_text())
                rows += marker["rows"]
                frames += int(marker["frames"])
        atomic_write_text(out / epic.CSV_NAME, epic.csv_text(rows))
    return {"out": str(out), "clips": len(rows), "videos": len(specs), "frames": frames, "rendered_videos": len(todo),
            "no_grasp_clips": sum(no_grasp(c, cfg.no_grasp_fraction) for c in range(clips))}
