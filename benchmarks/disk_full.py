"""A full disk during a checkpoint write: the previous checkpoint stays loadable, no temporary is left, and the
error says the disk is full (in one line through the CLI).

    mkdir -p /tmp/small && mount -t tmpfs -o size=2m tmpfs /tmp/small    # as root; any small file system will do
    PYTHONPATH=src python benchmarks/disk_full.py --dir /tmp/small

Prints one JSON object. Exit 0 when every check holds.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shutil
import sys
from pathlib import Path

import torch

from swim.atomic import is_temporary
from swim.errors import OutputError
from swim.hardware.safety import SafetyLimits
from swim.training import checkpoint as ckpt


def _fill(folder: Path, leave: int) -> Path:
    """Write a filler file until ``leave`` bytes are free on ``folder``'s file system."""
    filler = folder / "filler.bin"
    free = shutil.disk_usage(folder).free
    with open(filler, "wb") as fh:
        fh.write(b"\0" * max(0, free - leave))
    return filler


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dir", type=Path, required=True, help="a folder on a small file system (a few MB)")
    args = parser.parse_args()
    folder = args.dir / "disk-full-check"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir()
    torch.manual_seed(0)
    model = torch.nn.Linear(256, 256)  # 263 KB of weights, 526 KB of Adam state
    opt = torch.optim.Adam(model.parameters())
    model(torch.ones(1, 256)).sum().backward()
    opt.step()
    ckpt.save(folder / "checkpoint", config=SafetyLimits(), model=model, optimizer=opt, step=1)
    saved = {k: v.clone() for k, v in model.state_dict().items()}
    filler = _fill(folder, leave=200_000)
    with torch.no_grad():
        model.weight.add_(1.0)
    result: dict = {"free_bytes_before_write": shutil.disk_usage(folder).free}
    try:
        ckpt.save(folder / "checkpoint", config=SafetyLimits(), model=model, optimizer=opt, step=2)
        result["error"] = None
    except OutputError as exc:
        result["error"] = str(exc)
        result["errno"] = exc.errno
        result["caused_by"] = f"{type(exc.__cause__).__name__}: {str(exc.__cause__).splitlines()[0][:200]}"
    fresh = torch.nn.Linear(256, 256)
    state = ckpt.load(folder / "checkpoint", fresh, torch.optim.Adam(fresh.parameters()), restore_rng=False)
    result["previous_checkpoint_step"] = state.step
    result["previous_weights_intact"] = all(torch.equal(fresh.state_dict()[k], v) for k, v in saved.items())
    result["leftovers"] = [p.name for p in folder.rglob("*") if is_temporary(p.name)]

    # the same through the CLI: a training run whose first checkpoint does not fit
    from swim.cli.main import main as swim
    from swim.synthetic.squares import write_clips

    filler.unlink()
    clips = write_clips(folder / "clips", 4, size=16)
    _fill(folder, leave=60_000)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = swim(["worldmodel", "pretrain", "--clips", str(clips), "--out", str(folder / "w"), "--preset", "debug",
                   "--set", "train.iterations=1", "--set", "train.pictures=false"])
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    result["cli"] = {"exit": rc, "stderr_lines": len(lines), "message": lines[-1] if lines else "",
                     "leftovers": [str(p.relative_to(folder)) for p in (folder / "w").rglob("*") if is_temporary(p.name)]
                     if (folder / "w").exists() else []}
    shutil.rmtree(folder, ignore_errors=True)
    print(json.dumps(result, indent=2).replace(str(args.dir), "DIR"))
    ok = (result["error"] and "disk is full" in result["error"] and result["previous_checkpoint_step"] == 1
          and result["previous_weights_intact"] and not result["leftovers"] and rc == 2 and len(lines) == 1
          and "disk is full" in lines[-1] and not result["cli"]["leftovers"])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
