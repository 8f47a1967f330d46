"""``swim verify PATH``: check a folder's files against the sha256 manifests swim wrote with them (:mod:`swim.manifest`)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from swim.cli.common import print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify", help="check the files of a stage folder, checkpoint, agent folder or whole run against "
                                      "their sha256 manifests")
    p.add_argument("path", help="a folder with a manifest.json, or a `swim run` folder (every stage and the agent folder)")
    p.add_argument("--json", action="store_true", help="print what was checked as JSON")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=_verify)


def folders_of(path: Path) -> list[Path]:
    """The folders under ``path`` that carry a manifest, outermost first; a nested manifest (a checkpoint inside a
    stage) is covered by its parent's and still checked on its own."""
    return sorted((m.parent for m in path.rglob("manifest.json")), key=lambda p: (len(p.parts), str(p)))


def _verify(args: argparse.Namespace) -> int:
    from swim.errors import UserError
    from swim.manifest import check_manifest

    path = Path(args.path)
    if not path.is_dir():
        raise UserError(f"{path}: no such folder")
    start = time.perf_counter()
    folders = folders_of(path)
    if not folders:
        raise UserError(f"{path}: no manifest.json in it or below; it was written before swim recorded sha256 sums "
                        "(nothing to check against)")
    files = size = 0
    for folder in folders:
        entries = check_manifest(folder)
        files += len(entries)
        size += sum(e["size"] for e in entries.values())
    unlisted = [p for p in (path / "stages").glob("*/stage.json") if not (p.parent / "manifest.json").is_file()] \
        if (path / "stages").is_dir() else []
    summary = {"path": str(path), "folders": len(folders), "files": files, "bytes": size,
               "seconds": round(time.perf_counter() - start, 3), "stages_without_manifest": [str(p.parent) for p in unlisted]}
    if args.json:
        print_json(summary)
    else:
        print(f"ok: {files} files ({size / 1e6:.1f} MB) in {len(folders)} folders match their manifests "
              f"({summary['seconds']:.2f} s)" + (f"; {len(unlisted)} stages predate manifests and were not checked"
                                                 if unlisted else ""))
    return 0
