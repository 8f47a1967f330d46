"""EPIC-KITCHENS-100 action annotations (``EPIC_100_train.csv``, ``EPIC_100_validation.csv``).

Columns of the release (all are read; the ones extraction needs are required)::

    narration_id, participant_id, video_id, narration_timestamp, start_timestamp, stop_timestamp,
    start_frame, stop_frame, narration, verb, verb_class, noun, noun_class, all_nouns, all_noun_classes

``start_frame`` and ``stop_frame`` are 1-indexed numbers of the ``rgb_frames`` JPEGs, both inside the segment.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

from swim.errors import SwimError

COLUMNS = (
    "narration_id", "participant_id", "video_id", "narration_timestamp", "start_timestamp", "stop_timestamp",
    "start_frame", "stop_frame", "narration", "verb", "verb_class", "noun", "noun_class", "all_nouns", "all_noun_classes",
)
REQUIRED = ("narration_id", "participant_id", "video_id", "start_frame", "stop_frame", "narration", "verb", "noun")
_ID = re.compile(r"^[A-Za-z0-9_.-]+$")


class AnnotationError(SwimError, ValueError):
    """An annotation file that is missing, lacks a column, or holds a bad value (names file, row, column)."""


@dataclass(frozen=True)
class EpicAction:
    """One annotated action segment (frames 1-indexed, inclusive)."""

    narration_id: str
    participant_id: str
    video_id: str
    start_frame: int
    stop_frame: int
    narration: str = ""
    verb: str = ""
    noun: str = ""
    verb_class: int = -1
    noun_class: int = -1
    start_timestamp: str = ""
    stop_timestamp: str = ""

    @property
    def num_frames(self) -> int:
        return self.stop_frame - self.start_frame + 1


def _int(value: str, path: Path, row: int, column: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise AnnotationError(f"{path}: row {row} column {column!r} = {value!r} is not an integer") from None


def read_annotations(path: str | Path) -> list[EpicAction]:
    """All actions of one EPIC_100 CSV, in file order."""
    path = Path(path)
    try:
        fh = open(path, newline="", encoding="utf-8")
    except OSError as e:
        raise AnnotationError(f"{path}: cannot read annotations ({e.strerror})") from None
    with fh:
        try:
            return _read_rows(csv.DictReader(fh), path)
        except (UnicodeDecodeError, csv.Error) as e:  # bytes that are not UTF-8 text, a NUL byte, a runaway quote
            raise AnnotationError(f"{path}: not a readable CSV file ({e}); expected the EPIC_100 annotations") from None


def _read_rows(reader: csv.DictReader, path: Path) -> list[EpicAction]:
    """The actions of an open annotations CSV (``path`` names it in errors)."""
    header = reader.fieldnames or []
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise AnnotationError(
            f"{path}: annotations CSV lacks required column {missing[0]!r}"
            + (f" (and {missing[1:]})" if len(missing) > 1 else "")
            + f"; expected the EPIC_100 header: {', '.join(COLUMNS)}"
        )
    actions = []
    for row_no, row in enumerate(reader, start=2):
        for c in REQUIRED:
            if row.get(c) is None:
                raise AnnotationError(f"{path}: row {row_no} has no value for column {c!r} (short row)")
        start = _int(row["start_frame"], path, row_no, "start_frame")
        stop = _int(row["stop_frame"], path, row_no, "stop_frame")
        if start < 1 or stop < start:
            raise AnnotationError(f"{path}: row {row_no}: start_frame {start} / stop_frame {stop}: need 1 <= start_frame <= stop_frame")
        nid = row["narration_id"]
        if not _ID.match(nid):
            raise AnnotationError(f"{path}: row {row_no} column 'narration_id' = {nid!r} must match [A-Za-z0-9_.-]+")
        vid = row["video_id"]
        if not _ID.match(vid):
            raise AnnotationError(f"{path}: row {row_no} column 'video_id' = {vid!r} must match [A-Za-z0-9_.-]+")
        actions.append(
            EpicAction(
                narration_id=nid,
                participant_id=row["participant_id"],
                video_id=vid,
                start_frame=start,
                stop_frame=stop,
                narration=row["narration"],
                verb=row["verb"],
                noun=row["noun"],
                verb_class=_int(row.get("verb_class") or "-1", path, row_no, "verb_class"),
                noun_class=_int(row.get("noun_class") or "-1", path, row_no, "noun_class"),
                start_timestamp=row.get("start_timestamp") or "",
                stop_timestamp=row.get("stop_timestamp") or "",
            )
        )
    return actions


def find_annotation_files(root: str | Path) -> list[Path]:
    """The EPIC_100 annotation CSVs directly in ``root`` (train, validation, ...; test has no frames)."""
    root = Path(root)
    if not root.is_dir():
        raise AnnotationError(f"{root}: not a directory; pass the EPIC-KITCHENS root (annotation CSV + PXX/rgb_frames)")
    files = sorted(p for p in root.glob("EPIC_100_*.csv") if "test_timestamps" not in p.name)
    if not files:
        raise AnnotationError(
            f"{root}: no annotations CSV (EPIC_100_train.csv / EPIC_100_validation.csv) found; "
            "put the EPIC-KITCHENS-100 annotation CSVs in the root or pass --annotations FILE"
        )
    return files
