"""Bad inputs tried as a new user would, through the CLI: what each gives (exit code, first line of stderr) and
whether the command's output path was left as it was.

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/bad_inputs.py [--json OUT.json] [--group detector]

Prints a markdown table (docs/reliability.md quotes it). Every input is made here, small: synthetic episodes and
clips (``swim.synthetic.squares``), untrained debug checkpoints (the detector's too), a toy EPIC root
(``swim.synthetic.epic``) and LeRobot v2.1 datasets written as LeRobot writes them (the helpers of
``tests/test_lerobot_import.py``). ``--group`` runs one group of cases (``detector``: the learned and
open-vocabulary detectors' folders, ``swim detector detect`` and ``swim collect --detector``, about 10 s; its rows
are numbered from 1, they come last in the whole table).
Exit code 2 with one line is the expected answer; 1 (a traceback) would be a bug.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # LeRobot dataset writers shared with the tests

from swim.cli.main import main  # noqa: E402


def _truncate(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def _flip(path: Path, at: float = 0.6) -> None:
    data = bytearray(path.read_bytes())
    for k in range(8):
        data[int(len(data) * at) + k] ^= 0x5A
    path.write_bytes(bytes(data))


def _rewrite(path: Path, change: Callable[[dict, dict], None]) -> None:
    from swim.data.npz import Record, write_record

    with Record(path) as rec:
        arrays, meta = {k: rec[k].copy() for k in rec.fields}, rec.meta
    change(arrays, meta)
    write_record(path, arrays, meta)


DETECTOR_NAMES = ["drawer unit", "knife"]  # the untrained detector's objects


class Bench:
    """Fixtures made once; ``case`` copies what it damages into a fresh folder."""

    def __init__(self, tmp: Path) -> None:
        from swim.affordance.config import AffordanceConfig
        from swim.affordance.model import AffordanceModel
        from swim.training import checkpoint as ckpt
        from swim.worldmodel.config import WorldModelJobConfig
        from swim.worldmodel.model import WorldModel
        from swim.synthetic.squares import write_clips, write_episodes

        self.tmp = tmp
        self.eps = write_episodes(tmp / "eps", 3, size=32)
        for p in sorted(self.eps.glob("episode_*.npz")):
            _rewrite(p, lambda a, m: m.update(task="veggies"))
        self.clips = write_clips(tmp / "clips", 3, size=32)
        job = WorldModelJobConfig.preset("debug")
        ckpt.save(tmp / "wm" / "checkpoint", config=job, model=WorldModel(job.model))
        g = AffordanceConfig.preset("debug")
        ckpt.save(tmp / "g" / "checkpoint", config=g, model=AffordanceModel(g.model))
        from swim.detection.config import DetectorConfig
        from swim.detection.model import BoxNet

        d = DetectorConfig.preset("debug")
        ckpt.save(tmp / "det" / "checkpoint", config=d, model=BoxNet(d.model, DETECTOR_NAMES),
                  extra={"names": DETECTOR_NAMES})
        from PIL import Image

        Image.fromarray(np.zeros((64, 64, 3), np.uint8)).save(tmp / "goal.png")
        self.n = 0
        self.rows: list[dict] = []

    def fresh(self, src: Path) -> Path:
        self.n += 1
        dst = self.tmp / f"case{self.n:03d}" / src.name
        shutil.copytree(src, dst)
        return dst

    def case(self, name: str, argv: list[str], out: Path | None = None) -> None:
        before = sorted(os.listdir(out)) if out is not None and out.exists() else None
        err = io.StringIO()
        start = time.perf_counter()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse
                rc = int(exc.code or 0)
        lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
        after = sorted(os.listdir(out)) if out is not None and out.exists() else None
        self.rows.append({"case": name, "rc": rc, "lines": len(lines), "seconds": round(time.perf_counter() - start, 2),
                          "message": lines[-1] if lines else "", "output_unchanged": None if out is None else before == after})


def cases(b: Bench) -> None:
    t = b.tmp
    fin = ["worldmodel", "finetune", "--preset", "debug", "--rewards", "none", "--out"]

    def eps_with(change: Callable[[Path], None], index: int = 1) -> Path:
        d = b.fresh(b.eps)
        change(sorted(d.glob("episode_*.npz"))[index])
        return d

    out = t / "none"
    b.case("finetune: --episodes folder missing", fin + [str(out), "--episodes", str(t / "nope")], out)
    d = b.fresh(b.eps)
    (d / "format.json").unlink()
    b.case("finetune: episode folder without format.json", fin + [str(out), "--episodes", str(d)], out)
    d = b.fresh(b.eps)
    (d / "format.json").write_text(json.dumps({"format": "swim.episodes", "version": 9}))
    b.case("finetune: format.json of another version", fin + [str(out), "--episodes", str(d)], out)
    b.case("finetune: truncated episode", fin + [str(out), "--episodes", str(eps_with(_truncate))], out)
    b.case("finetune: episode with flipped bytes", fin + [str(out), "--episodes", str(eps_with(_flip))], out)
    b.case("finetune: empty episode file", fin + [str(out), "--episodes", str(eps_with(lambda p: p.write_bytes(b"")))], out)
    b.case("finetune: NaN in an action", fin + [str(out), "--episodes", str(eps_with(
        lambda p: _rewrite(p, lambda a, m: a["actions"].__setitem__((0, 3), np.nan))))], out)
    b.case("finetune: actions of shape (T, 8)", fin + [str(out), "--episodes", str(eps_with(
        lambda p: _rewrite(p, lambda a, m: a.__setitem__("actions", a["actions"][:, :8]))))], out)
    b.case("finetune: rgb stored as float", fin + [str(out), "--episodes", str(eps_with(
        lambda p: _rewrite(p, lambda a, m: a.__setitem__("rgb", a["rgb"].astype(np.float32)))))], out)
    b.case("finetune: episode without 'depth'", fin + [str(out), "--episodes", str(eps_with(
        lambda p: _rewrite(p, lambda a, m: a.pop("depth"))))], out)
    b.case("finetune: meta without 'seed'", fin + [str(out), "--episodes", str(eps_with(
        lambda p: _rewrite(p, lambda a, m: m.pop("seed"))))], out)
    b.case("finetune: inf in depth", fin + [str(out), "--episodes", str(eps_with(
        lambda p: _rewrite(p, lambda a, m: a["depth"].__setitem__((0, 0, 0), np.inf))))], out)
    init = b.fresh(t / "wm")
    _truncate(init / "checkpoint" / "model.safetensors")
    b.case("finetune: --init with a truncated model.safetensors", fin + [str(out), "--episodes", str(b.eps), "--init", str(init)], out)
    init = b.fresh(t / "wm")
    (init / "checkpoint" / "config.json").write_text("{not json")
    b.case("finetune: --init with a broken config.json", fin + [str(out), "--episodes", str(b.eps), "--init", str(init)], out)
    b.case("finetune: --init of another model config", ["worldmodel", "finetune", "--preset", "quick", "--rewards", "none",
           "--out", str(out), "--episodes", str(b.eps), "--init", str(t / "wm")], out)
    b.case("finetune: --init folder missing", fin + [str(out), "--episodes", str(b.eps), "--init", str(t / "nope")], out)
    (t / "a_file").write_text("")
    b.case("finetune: --out is a file", fin + [str(t / "a_file"), "--episodes", str(b.eps)])
    b.case("finetune: --set unknown key", fin + [str(out), "--episodes", str(b.eps), "--set", "train.nope=1"], out)
    b.case("finetune: --set value of the wrong type", fin + [str(out), "--episodes", str(b.eps), "--set", "train.lr=fast"], out)
    (t / "cfg.json").write_text("[1, 2")
    b.case("finetune: --config broken JSON", fin + [str(out), "--episodes", str(b.eps), "--config", str(t / "cfg.json")], out)
    (t / "cfg2.json").write_text(json.dumps({"train": {"lr": [1, 2]}}))
    b.case("finetune: --config with a list for a number", fin + [str(out), "--episodes", str(b.eps), "--config", str(t / "cfg2.json")], out)
    (t / "cfg3.json").write_bytes(b"\xff\xfe{}")
    b.case("finetune: --config not UTF-8", fin + [str(out), "--episodes", str(b.eps), "--config", str(t / "cfg3.json")], out)
    held = t / "held"
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT / 'src')!r})
        from swim.data.lock import claim
        with claim({str(held)!r}, "swim worldmodel finetune"):
            print("holding", flush=True)
            time.sleep(120)""")], stdout=subprocess.PIPE, text=True)
    holder.stdout.readline()
    b.case("finetune: --out in use by another process", fin + [str(held), "--episodes", str(b.eps)], held)
    holder.kill()
    holder.wait()

    pre = ["worldmodel", "pretrain", "--preset", "debug", "--out", str(out), "--clips"]
    b.case("pretrain: clip folder missing", pre + [str(t / "nope")], out)
    d = b.fresh(b.clips)
    _truncate(sorted(d.glob("shard-*/*.npz"))[0])
    b.case("pretrain: truncated clip", pre + [str(d)], out)
    d = b.fresh(b.clips)
    _rewrite(sorted(d.glob("shard-*/*.npz"))[0], lambda a, m: a.__setitem__("frames", a["frames"][:1]))
    b.case("pretrain: clip with one keyframe", pre + [str(d)], out)
    d = b.fresh(b.clips)
    _rewrite(sorted(d.glob("shard-*/*.npz"))[0], lambda a, m: a["trajectory"].__setitem__((0, 0), np.nan))
    b.case("pretrain: NaN in a clip's trajectory", pre + [str(d)], out)
    m = b.fresh(t / "wm")
    _truncate(m / "checkpoint" / "model.safetensors", 0.1)
    b.case("rollout: --model with a truncated model.safetensors",
           ["worldmodel", "rollout", "--model", str(m), "--episodes", str(b.eps), "--out", str(t / "r.png")])

    dep = ["deploy", "--task", "veggies", "--episodes", str(b.eps), "--trials", "1", "--preset", "debug", "--out", str(out)]
    m = b.fresh(t / "wm")
    _truncate(m / "checkpoint" / "model.safetensors")
    b.case("deploy: --world-model with a truncated model.safetensors", dep + ["--world-model", str(m)], out)
    bad_png = t / "bad.png"
    bad_png.write_bytes((t / "goal.png").read_bytes()[:40])
    b.case("deploy: truncated --goal PNG", dep + ["--world-model", str(t / "wm"), "--goal", str(bad_png)], out)
    (t / "goal.txt").write_text("not an image")
    b.case("deploy: --goal is a text file", dep + ["--world-model", str(t / "wm"), "--goal", str(t / "goal.txt")], out)
    b.case("deploy: --goal missing", dep + ["--world-model", str(t / "wm"), "--goal", str(t / "nope.png")], out)
    b.case("deploy: unknown --task", ["deploy", "--task", "fridge", "--episodes", str(b.eps), "--world-model", str(t / "wm"),
                                      "--preset", "debug"])
    b.case("deploy: --trials 0", dep[:-2] + ["--trials", "0", "--world-model", str(t / "wm")])

    d = b.fresh(b.clips)
    (d / "format.json").unlink()
    b.case("affordance train: clips without format.json",
           ["affordance", "train", "--preset", "debug", "--clips", str(d), "--out", str(out)], out)
    d = b.fresh(b.clips)
    sorted(d.glob("shard-*/*.npz"))[1].write_bytes(b"PK\x03\x04garbage")
    b.case("affordance train: a clip that is garbage", ["affordance", "train", "--preset", "debug", "--clips", str(d),
                                                         "--out", str(out)], out)
    ov = ["affordance", "overlay", "--model", str(t / "g"), "--out", str(t / "o.png")]
    b.case("affordance overlay: truncated --image", ov + ["--image", str(bad_png)])
    np.save(t / "depth.npy", np.ones((3, 3), np.float32))
    b.case("affordance overlay: --depth of another size", ov + ["--image", str(t / "goal.png"), "--depth", str(t / "depth.npy")])
    b.case("affordance overlay: malformed --box", ov + ["--image", str(t / "goal.png"), "--box", "0,0,a,1"])
    g = b.fresh(t / "g")
    _flip(g / "checkpoint" / "model.safetensors", 0.001)
    b.case("affordance overlay: --model with a damaged header", ["affordance", "overlay", "--model", str(g),
                                                                 "--image", str(t / "goal.png"), "--out", str(t / "o.png")])

    col = ["collect", "--task", "veggies", "--policy", "random", "--out"]
    b.case("collect: --episodes 0", col + [str(out), "--episodes", "0"], out)
    b.case("collect: into episodes of another run", col + [str(b.fresh(b.eps)), "--episodes", "4"])
    b.case("collect: malformed --policy-arg", col + [str(out), "--episodes", "1", "--policy-arg", "std"], out)

    from swim.synthetic.epic import ToySegment, write_toy_epic

    epic = t / "epic"
    write_toy_epic(epic, [ToySegment(frames=30, contact_at=10)], size=(160, 96))
    ex = ["extract", "--preset", "debug", "--out", str(out), "--epic"]
    d = b.fresh(epic)
    (d / "EPIC_100_train.csv").write_bytes(b"narration_id,\x00\xff\xfe\n")
    b.case("extract: annotations CSV with a NUL byte and no UTF-8", ex + [str(d)], out)
    d = b.fresh(epic)
    text = (d / "EPIC_100_train.csv").read_text().splitlines()
    (d / "EPIC_100_train.csv").write_text("\n".join([text[0].replace("stop_frame", "end_frame")] + text[1:]) + "\n")
    b.case("extract: annotations CSV lacking stop_frame", ex + [str(d)], out)
    kept = ["extract", "--preset", "debug", "--epic"]  # these run: the clip is rejected and listed in the summary
    d = b.fresh(epic)
    _truncate(next(d.glob("hand-objects/*/*.pkl")))
    b.case("extract: truncated detections pickle (clip rejected, listed)", kept + [str(d), "--out", str(t / "x1")])
    d = b.fresh(epic)
    _truncate(sorted(d.glob("*/rgb_frames/*/*.jpg"))[12], 0.7)
    b.case("extract: truncated JPEG frame (clip rejected, listed)", kept + [str(d), "--out", str(t / "x2")])
    b.case("extract: malformed --shard", ex + [str(epic), "--shard", "3/2"], out)

    from test_lerobot_import import make_v21

    lr = make_v21(t / "lerobot", video=True)
    imp = ["data", "import-lerobot", "--out", str(out), "--root"]
    d = b.fresh(lr)
    (d / "meta" / "info.json").write_text("{")
    b.case("import-lerobot: broken info.json", imp + [str(d)], out)
    d = b.fresh(lr)
    info = json.loads((d / "meta" / "info.json").read_text())
    (d / "meta" / "info.json").write_text(json.dumps({**info, "codebase_version": "v1.6"}))
    b.case("import-lerobot: unsupported codebase_version", imp + [str(d)], out)
    d = b.fresh(lr)
    (d / "meta" / "info.json").write_text(json.dumps([info]))
    b.case("import-lerobot: info.json holding a list", imp + [str(d)], out)
    d = b.fresh(lr)
    _truncate(next(d.glob("data/*/episode_000001.parquet")))
    b.case("import-lerobot: truncated parquet (second episode)", imp + [str(d)], out)
    d = b.fresh(lr)
    next(d.glob("videos/*/*/episode_000001.mp4")).unlink()
    b.case("import-lerobot: missing video (second episode)", imp + [str(d)], out)
    d = b.fresh(lr)
    _truncate(next(d.glob("videos/*/*/episode_000000.mp4")), 0.3)
    b.case("import-lerobot: truncated video", imp + [str(d)], out)

    b.case("run: malformed --seeds", ["run", "--preset", "debug", "--out", str(out), "--seeds", "0,x"], out)
    run = t / "run"
    (run / "stages" / "humanvideo").mkdir(parents=True)
    (run / "stages" / "humanvideo" / "stage.json").write_text("{broken")
    b.case("run: a damaged stage.json in the run folder", ["run", "--preset", "debug", "--out", str(run)])


def detector_cases(b: Bench) -> None:
    """The detectors' inputs: learned-detector folders (missing, damaged, incomplete, another model's), folders given
    as OWLv2 weights, images and names of ``swim detector detect``, and ``swim collect --detector``."""
    t = b.tmp
    (t / "a_file").write_text("")  # as cases() makes them: this group also runs alone
    (t / "bad.png").write_bytes((t / "goal.png").read_bytes()[:40])
    box_dir = t / "boxes"  # the folder of detect's --out PNG: created only by a detection that succeeds
    det = ["detector", "detect", "--image", str(t / "goal.png"), "--objects", "knife", "--out", str(box_dir / "b.png"),
           "--detector"]

    def det_with(name: str, change: Callable[[Path], None]) -> Path:
        d = b.fresh(t / "det")
        change(d / "checkpoint" / name)
        return d

    def set_widths(p: Path) -> None:
        cfg = json.loads(p.read_text())
        cfg["model"]["widths"] = [8, 8, 16, 32]
        p.write_text(json.dumps(cfg))

    b.case("detector detect: --detector folder missing", det + [str(t / "nope")], box_dir)
    b.case("detector detect: --detector is a file", det + [str(t / "a_file")], box_dir)
    b.case("detector detect: truncated model.safetensors", det + [str(det_with("model.safetensors", _truncate))], box_dir)
    b.case("detector detect: checkpoint without model.safetensors",
           det + [str(det_with("model.safetensors", Path.unlink))], box_dir)
    b.case("detector detect: checkpoint without config.json", det + [str(det_with("config.json", Path.unlink))], box_dir)
    b.case("detector detect: broken config.json",
           det + [str(det_with("config.json", lambda p: p.write_text("{not json")))], box_dir)
    b.case("detector detect: truncated state.pt", det + [str(det_with("state.pt", _truncate))], box_dir)
    b.case("detector detect: config of another network than the weights", det + [str(det_with("config.json", set_widths))],
           box_dir)
    b.case("detector detect: G's checkpoint as --detector", det + [str(t / "g")], box_dir)
    b.case("detector detect: W's checkpoint as --detector", det + [str(t / "wm")], box_dir)
    owl = t / "owl"  # transformers weights given without --open-vocab
    owl.mkdir()
    (owl / "config.json").write_text(json.dumps({"model_type": "owlv2"}))
    (owl / "model.safetensors").write_bytes(b"")
    b.case("detector detect: OWLv2 weights without --open-vocab", det + [str(owl)], box_dir)
    ov = ["detector", "detect", "--open-vocab", "--image", str(t / "goal.png"), "--objects", "knife", "--out",
          str(box_dir / "b.png"), "--detector"]
    b.case("detector detect --open-vocab: weights folder missing", ov + [str(t / "nope")], box_dir)
    b.case("detector detect --open-vocab: a learned detector's folder", ov + [str(t / "det")], box_dir)
    (t / "not_hf").mkdir()
    (t / "not_hf" / "config.json").write_text(json.dumps({"architectures": ["X"]}))
    b.case("detector detect --open-vocab: config.json without model_type", ov + [str(t / "not_hf")], box_dir)
    (owl / "model.safetensors").unlink()
    (owl / "pytorch_model.bin").write_bytes(b"pickle")
    b.case("detector detect --open-vocab: pickled weights only", ov + [str(owl)], box_dir)
    good = det[:det.index("--image")] + ["--detector", str(t / "det"), "--out", str(box_dir / "b.png")]
    b.case("detector detect: truncated --image", good + ["--image", str(t / "bad.png"), "--objects", "knife"], box_dir)
    b.case("detector detect: --objects the detector does not know", good + ["--image", str(t / "goal.png"), "--objects",
           "knife,mug"], box_dir)
    b.case("detector detect: empty name in --objects", good + ["--image", str(t / "goal.png"), "--objects", "knife,"],
           box_dir)

    col = ["collect", "--task", "drawer", "--policy", "affordance", "--affordance", str(t / "g"), "--episodes", "1",
           "--image-size", "64", "--out", str(t / "col")]
    b.case("collect: G's checkpoint as --detector", col + ["--detector", str(t / "g")], t / "col")
    b.case("collect: --objects the detector does not know", col + ["--detector", str(t / "det"), "--objects", "mug"],
           t / "col")


GROUPS = {"all": (cases, detector_cases), "detector": (detector_cases,)}


def main_() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="also write the rows as JSON")
    parser.add_argument("--group", choices=sorted(GROUPS), default="all", help="run only these cases (default all)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="swim-bad-inputs-") as tmp:
        bench = Bench(Path(tmp))
        for group in GROUPS[args.group]:
            group(bench)
        rows = bench.rows
    tmp_prefix = tmp
    print("| # | bad input | exit | stderr lines | output left as it was | message |")
    print("|---|---|---|---|---|---|")
    for i, r in enumerate(rows, 1):
        msg = r["message"].replace(tmp_prefix, "…").replace("|", "\\|")
        same = {None: "-", True: "yes", False: "**no**"}[r["output_unchanged"]]
        print(f"| {i} | {r['case']} | {r['rc']} | {r['lines']} | {same} | {msg[:240]} |")
    bugs = [r for r in rows if r["rc"] not in (0, 2) or r["lines"] > 1 and r["rc"] == 2]
    print(f"\n{len(rows)} bad inputs; {sum(r['rc'] == 2 for r in rows)} refused in one line; "
          f"{sum(r['output_unchanged'] is False for r in rows)} changed their output; {len(bugs)} other answers")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main_())
