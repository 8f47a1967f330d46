"""EPIC-KITCHENS-100 naming and annotation rows: ids, frame file names, timestamps, the CSV columns."""

from __future__ import annotations

import csv
import io
from pathlib import Path

# exactly the columns of EPIC_100_train.csv, in order
COLUMNS = (
    "narration_id", "participant_id", "video_id", "narration_timestamp", "start_timestamp", "stop_timestamp",
    "start_frame", "stop_frame", "narration", "verb", "verb_class", "noun", "noun_class", "all_nouns", "all_noun_classes",
)
CSV_NAME = "EPIC_100_train.csv"
# EPIC-KITCHENS-100 class ids of the verbs and nouns the generator uses
VERB_CLASSES = {"take": 0, "open": 3}
NOUN_CLASSES = {"knife": 4, "lid": 6, "cupboard": 3, "drawer": 8, "fridge": 12, "cup": 13, "bottle": 15, "onion": 16, "potato": 30,
                "carrot": 41, "tomato": 43}


def participant_id(p: int) -> str:
    """0 -> 'P01'."""
    return f"P{p + 1:02d}"


def video_id(p: int, v: int) -> str:
    """(0, 0) -> 'P01_01'."""
    return f"{participant_id(p)}_{v + 1:02d}"


def frame_name(frame: int) -> str:
    """1 -> 'frame_0000000001.jpg' (EPIC frames are 1-indexed)."""
    return f"frame_{frame:010d}.jpg"


def frames_dir(root: Path, vid: str) -> Path:
    return root / vid.split("_")[0] / "rgb_frames" / vid


def timestamp(seconds: float) -> str:
    """HH:MM:SS.ss as in the EPIC CSVs."""
    cs = int(round(seconds * 100))
    h, rem = divmod(cs, 360000)
    m, rem = divmod(rem, 6000)
    s, c = divmod(rem, 100)
    return f"{h:02d}:{m:02d}:{s:02d}.{c:02d}"


def row(vid: str, k: int, start_frame: int, stop_frame: int, fps: float, verb: str, noun: str) -> dict[str, str]:
    """One annotation row (all values as the CSV writes them)."""
    start, stop = timestamp((start_frame - 1) / fps), timestamp((stop_frame - 1) / fps)
    return {
        "narration_id": f"{vid}_{k}", "participant_id": vid.split("_")[0], "video_id": vid,
        "narration_timestamp": start, "start_timestamp": start, "stop_timestamp": stop,
        "start_frame": str(start_frame), "stop_frame": str(stop_frame), "narration": f"{verb} {noun}",
        "verb": verb, "verb_class": str(VERB_CLASSES[verb]), "noun": noun, "noun_class": str(NOUN_CLASSES[noun]),
        "all_nouns": f"['{noun}']", "all_noun_classes": f"[{NOUN_CLASSES[noun]}]",
    }


def csv_text(rows: list[dict[str, str]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()
