"""``swim extract`` over a data set: shards, worker processes, resume, and the kept/rejected summary.

Input: an EPIC-KITCHENS-100 root (``EPIC_100_*.csv`` + ``PXX/rgb_frames/PXX_YY/`` or ``PXX/videos/PXX_YY.MP4``)
and detections in the release layout (``DET/PXX/PXX_YY.pkl``, default ``ROOT/hand-objects``; a ``.pkl`` beside
a video file wins). Output: a ``swim.clips`` directory (:mod:`swim.data.clips`), one shard folder per
``--shard i/n``, and ``extract_summary.shard-IIIII.json``. A clip whose record exists is skipped, so an
interrupted run resumes where it stopped; every record is written atomically after the whole clip succeeded.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from swim.atomic import atomic_write_text, remove_stale_temporaries
from swim.data.clips import ClipWriter, shard_dir
from swim.data.lock import claim
from swim.data.npz import DataFormatError, read_json_object
from swim.video.detections import DetectionFormatError, FrameDetections, detections_path, read_video_detections
from swim.extraction.extract import REASONS, ExtractionConfig, Rejected, extract_clip
from swim.progress import progress_bar
from swim.video.annotations import AnnotationError, EpicAction, find_annotation_files, read_annotations
from swim.video.frames import FrameError, FrameFolder, FrameSource, MissingFrameError
from swim.video.sampling import shard_items
from swim.video.videofile import VideoFile

VIDEO_SUFFIXES = (".MP4", ".mp4", ".mkv", ".avi", ".mov", ".webm")
MAX_ERRORS_KEPT = 50


@dataclass(frozen=True)
class Inputs:
    """Where one extraction reads from."""

    epic: Path
    detections: Path

    def video_file(self, video_id: str) -> Path | None:
        participant = video_id.split("_")[0]
        for suffix in VIDEO_SUFFIXES:
            p = self.epic / participant / "videos" / f"{video_id}{suffix}"
            if p.is_file():
                return p
        return None

    def frames(self, video_id: str) -> FrameSource:
        folder = FrameFolder(self.epic, video_id)
        if folder.exists():
            return folder
        video = self.video_file(video_id)
        if video is not None:
            return VideoFile(video, video_id)
        raise MissingFrameError(
            f"{folder.dir}: no frames for video {video_id} (expected this folder of frame_0000000001.jpg ... "
            f"or a video file {self.epic / video_id.split('_')[0] / 'videos' / (video_id + '.MP4')})"
        )

    def detections_file(self, video_id: str) -> Path:
        video = self.video_file(video_id)
        if video is not None and video.with_suffix(".pkl").is_file():
            return video.with_suffix(".pkl")
        return detections_path(self.detections, video_id)


def load_actions(epic: Path, annotations: list[Path] | None = None) -> list[EpicAction]:
    """Every action of the annotation CSVs, ordered by video then start frame (one per narration id)."""
    files = annotations or find_annotation_files(epic)
    seen: dict[str, EpicAction] = {}
    for f in files:
        for a in read_annotations(f):
            seen.setdefault(a.narration_id, a)
    if not seen:
        raise AnnotationError(f"{', '.join(map(str, files))}: no annotated actions (the CSV has a header but no rows)")
    return sorted(seen.values(), key=lambda a: (a.video_id, a.start_frame, a.narration_id))


# --- worker side ------------------------------------------------------------------------------

_cache: dict[tuple, object] = {}  # per worker process: the detections (or the error) of the last video read


def _detections(inputs: Inputs, video_id: str) -> dict[int, FrameDetections]:
    path = inputs.detections_file(video_id)
    try:
        st = path.stat()
        key: tuple = (str(path), video_id, st.st_mtime_ns, st.st_size)
    except OSError:
        key = (str(path), video_id, None, None)
    if key not in _cache:
        _cache.clear()
        try:
            if key[2] is None:
                raise Rejected("missing_detections", f"{path}: no detections file for video {video_id} (pass --detections DIR)")
            _cache[key] = read_video_detections(path, expected_video_id=video_id)
        except DetectionFormatError as e:
            _cache[key] = Rejected("bad_detections", str(e))
        except Rejected as e:
            _cache[key] = e
    got = _cache[key]
    if isinstance(got, Rejected):
        raise got
    return got  # type: ignore[return-value]


@dataclass(frozen=True)
class _Task:
    action: EpicAction
    inputs: Inputs
    out: Path
    shard: int
    cfg: ExtractionConfig


def _run_one(task: _Task) -> tuple[str, str, str, int]:
    """(narration_id, "kept" | "existing" | reason, message, frames in the segment)."""
    a = task.action
    writer = ClipWriter(task.out, shard=task.shard)
    if writer.exists(a.narration_id):
        return a.narration_id, "existing", "", a.num_frames
    try:
        dets = _detections(task.inputs, a.video_id)
        clip = extract_clip(a, task.inputs.frames(a.video_id), dets, task.cfg)
    except Rejected as e:
        return a.narration_id, e.reason, e.message, a.num_frames
    except MissingFrameError as e:
        return a.narration_id, "missing_frame", f"{a.narration_id}: {e}", a.num_frames
    except FrameError as e:
        return a.narration_id, "corrupt_frame", f"{a.narration_id}: {e}", a.num_frames
    writer.write(clip)
    return a.narration_id, "kept", "", a.num_frames


# --- driver -----------------------------------------------------------------------------------


def _check_config(out: Path, cfg: ExtractionConfig) -> None:
    """A resumed run must use the settings the existing clips were made with."""
    fmt = out / "format.json"
    if not fmt.exists():
        return
    old = read_json_object(fmt).get("extraction")
    if old is not None and old != cfg.to_dict():
        changed = sorted(k for k in set(old) | set(cfg.to_dict()) if old.get(k) != cfg.to_dict().get(k))
        raise DataFormatError(
            f"{fmt}: these clips were extracted with other settings ({', '.join(changed)} differ); "
            "resume with the same --preset/--set, or write to a new --out"
        )


def run_extraction(
    epic: str | Path,
    out: str | Path,
    cfg: ExtractionConfig,
    detections: str | Path | None = None,
    annotations: list[Path] | None = None,
    workers: int = 1,
    shard: tuple[int, int] = (0, 1),
) -> dict:
    """Extract every action of shard ``shard = (i, n)``; returns (and saves) the summary.

    The summary: ``clips``, ``kept`` (``written`` now + ``existing`` from before), ``rejected`` by reason,
    ``errors`` (the first messages, naming file and field), ``frames``, ``seconds``.
    """
    epic, out = Path(epic), Path(out)
    inputs = Inputs(epic, Path(detections) if detections else epic / "hand-objects")
    actions = shard_items(load_actions(epic, annotations), *shard)
    _check_config(out, cfg)
    with claim(shard_dir(out, shard[0]), "swim extract"):  # shards of one root are written by parallel jobs
        remove_stale_temporaries(out, recursive=False)  # format.json's, of dead writers of this host
        ClipWriter(out, shard=shard[0], extraction=cfg.to_dict())
        tasks = [_Task(a, inputs, out, shard[0], cfg) for a in actions]
        counts: Counter[str] = Counter()
        errors: list[str] = []
        frames = 0
        t0 = time.perf_counter()
        # the pool is forked before the progress bar starts its refresh thread (fork with threads can hang)
        pool = mp.get_context("fork").Pool(workers) if workers > 1 and len(tasks) > 1 else None
        try:
            results = (
                pool.imap(_run_one, tasks, chunksize=max(1, min(8, len(tasks) // (4 * workers))))
                if pool is not None
                else map(_run_one, tasks)
            )
            with progress_bar() as bar:
                job = bar.add_task(f"extract shard {shard[0]}/{shard[1]}", total=len(tasks), status="")
                for nid, status, message, n in results:
                    counts[status] += 1
                    if status != "existing":
                        frames += n
                    if status not in ("kept", "existing") and len(errors) < MAX_ERRORS_KEPT:
                        errors.append(message)
                    bar.update(job, advance=1, status=f"kept {counts['kept'] + counts['existing']}")
            if pool is not None:
                pool.close()
        finally:
            if pool is not None:
                pool.terminate()  # after close(): a no-op for finished workers; on an interrupt it stops them
                pool.join()
        seconds = time.perf_counter() - t0
        summary = {
            "clips": len(tasks),
            "kept": counts["kept"] + counts["existing"],
            "written": counts["kept"],
            "existing": counts["existing"],
            "rejected": {r: counts[r] for r in REASONS if counts[r]},
            "rejected_total": sum(counts[r] for r in REASONS),
            "errors": errors,
            "shard": f"{shard[0]}/{shard[1]}",
            "workers": workers,
            "frames": frames,
            "seconds": round(seconds, 3),
            "frames_per_second": round(frames / seconds, 1) if seconds > 0 else None,
            "out": str(out),
        }
        atomic_write_text(out / f"extract_summary.shard-{shard[0]:05d}.json", json.dumps(summary, indent=2) + "\n")
    return summary
