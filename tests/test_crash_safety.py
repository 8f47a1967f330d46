"""Crash safety: recognisable temporaries, their removal after SIGKILL, one writer per folder, full disks,
inputs checked before the output is touched, and one-line errors from the CLI."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from swim.cli.main import main
from swim import atomic
from swim.atomic import atomic_directory, atomic_path, is_temporary, remove_stale_temporaries, temporary_name
from swim.data.lock import LOCK, claim
from swim.errors import OutputError, SwimError

_SRC = str(Path(__file__).resolve().parents[1] / "src")


def _dead_pid() -> int:
    """The pid of a process that has exited (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _stale(folder: Path, target: str, kind: str = "swimtmp", pid: int | None = None, host: str = atomic.HOST) -> Path:
    return folder / f".{target}.{kind}~{host}~{pid or _dead_pid()}~abcd1234"


def test_temporaries_are_named_for_their_writer(tmp_path: Path) -> None:
    name = temporary_name("episode_000002.npz")
    assert name.startswith(".episode_000002.npz.swimtmp~") and f"~{os.getpid()}~" in name and is_temporary(name)
    assert not is_temporary("episode_000002.npz") and not is_temporary(LOCK)
    with atomic_path(tmp_path / "a.bin") as tmp:
        assert is_temporary(tmp.name)
        tmp.write_bytes(b"x")
    assert (tmp_path / "a.bin").read_bytes() == b"x" and os.listdir(tmp_path) == ["a.bin"]


def test_stale_temporaries_of_dead_writers_go_live_ones_stay(tmp_path: Path) -> None:
    dead_file = _stale(tmp_path, "episode_000002.npz")
    dead_file.write_bytes(b"partial")
    dead_dir = _stale(tmp_path / "sub", "checkpoint")
    dead_dir.mkdir(parents=True)
    (dead_dir / "model.safetensors").write_bytes(b"partial")
    live = _stale(tmp_path, "episode_000003.npz", pid=os.getppid())  # a live process: the test runner's parent
    live.write_bytes(b"writing")
    other_host = _stale(tmp_path, "x.npz", host="elsewhere")
    other_host.write_bytes(b"?")
    removed = remove_stale_temporaries(tmp_path)
    assert set(removed) == {dead_file, dead_dir} and live.exists() and other_host.exists()
    # an owner (holding the folder's lock) also removes other hosts' and untagged (older swim) temporaries
    legacy = tmp_path / ".episode_000004.npz.k2j4h5g6.tmp"
    legacy.write_bytes(b"")
    assert set(remove_stale_temporaries(tmp_path, owned=True)) == {other_host, legacy} and live.exists()


def test_a_replacement_killed_between_its_renames_puts_the_previous_directory_back(tmp_path: Path) -> None:
    old = _stale(tmp_path, "checkpoint", "swimold")
    old.mkdir()
    (old / "state.pt").write_text("previous")
    half = _stale(tmp_path, "checkpoint")
    half.mkdir()
    remove_stale_temporaries(tmp_path)
    assert (tmp_path / "checkpoint" / "state.pt").read_text() == "previous" and os.listdir(tmp_path) == ["checkpoint"]


def test_sigkill_during_a_write_leaves_a_temporary_that_the_next_claim_removes(tmp_path: Path) -> None:
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {_SRC!r})
        from swim.atomic import atomic_directory
        from swim.data.lock import claim
        with claim({str(tmp_path)!r}, "test writer"):
            with atomic_directory({str(tmp_path / "checkpoint")!r}) as tmp:
                (tmp / "model.safetensors").write_bytes(b"half")
                print("writing", flush=True)
                time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    with pytest.raises(OutputError, match=r"in use by `test writer` \(pid \d+"):
        with claim(tmp_path, "second"):
            pass
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert any(is_temporary(n) for n in os.listdir(tmp_path))  # what kill -9 leaves
    with claim(tmp_path, "resumed"):  # the kernel dropped the dead writer's lock
        assert sorted(os.listdir(tmp_path)) == [LOCK]
    assert os.listdir(tmp_path) == []


def test_a_failed_command_leaves_no_folder_behind(tmp_path: Path) -> None:
    out = tmp_path / "new" / "out"
    with pytest.raises(RuntimeError):
        with claim(out, "test"):
            (out / "tb").mkdir()
            raise RuntimeError("failed before writing a file")
    assert not (tmp_path / "new").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    with pytest.raises(RuntimeError):
        with claim(kept, "test"):
            raise RuntimeError("x")
    assert kept.is_dir() and os.listdir(kept) == []
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="not a folder"):
        with claim(tmp_path / "file", "test"):
            pass


def test_a_metrics_line_torn_by_a_kill_is_dropped_on_resume(tmp_path: Path) -> None:
    from swim.training.metrics import MetricsWriter, read_metrics

    (tmp_path / "metrics.jsonl").write_text('{"step": 1, "x": 1.0}\n{"step": 2, "x": 2.0}\n{"step": 3, "x"')
    MetricsWriter(tmp_path, resume_step=2, tensorboard=False).close()
    assert read_metrics(tmp_path) == [{"step": 1, "x": 1.0}, {"step": 2, "x": 2.0}]


def test_claims_nest_within_a_process(tmp_path: Path) -> None:
    with claim(tmp_path, "outer"):
        with claim(tmp_path, "inner"):
            pass
        assert (tmp_path / LOCK).exists()
    assert not (tmp_path / LOCK).exists()


def test_a_full_disk_keeps_the_previous_checkpoint_and_says_so(tmp_path: Path) -> None:
    with atomic_directory(tmp_path / "checkpoint") as tmp:
        (tmp / "state.pt").write_text("step 1")

    def full(path: Path) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    with pytest.raises(OutputError, match="the disk is full") as info:
        with atomic_directory(tmp_path / "checkpoint") as tmp:
            (tmp / "state.pt").write_text("step 2 (half")
            full(tmp / "model.safetensors")
    assert info.value.errno == errno.ENOSPC
    with pytest.raises(OutputError, match="the disk is full"):
        with atomic_path(tmp_path / "metrics.json") as tmp:
            full(tmp)
    assert (tmp_path / "checkpoint" / "state.pt").read_text() == "step 1" and sorted(os.listdir(tmp_path)) == ["checkpoint"]


def test_cli_prints_project_errors_in_one_line_and_bugs_with_a_traceback(tmp_path: Path, capsys, monkeypatch) -> None:
    bad = tmp_path / "config.json"
    bad.write_text("[1, 2")
    assert main(["worldmodel", "pretrain", "--clips", str(tmp_path), "--out", str(tmp_path / "o"), "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bad) in err and "Traceback" not in err
    with pytest.raises(SwimError):
        main(["--debug", "worldmodel", "pretrain", "--clips", str(tmp_path), "--out", str(tmp_path / "o"), "--config", str(bad)])
    from swim.cli import main as cli

    real = cli.build_parser

    def broken_parser():  # type: ignore[no-untyped-def]
        parser = real()
        parser.set_defaults(func=lambda args: [][1])  # a bug: an IndexError no user input explains
        return parser

    monkeypatch.setattr(cli, "build_parser", broken_parser)
    assert cli.main([]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "IndexError" in err and "internal error" in err
    assert not (tmp_path / "o").exists()


def _rewrite(path: Path, change) -> None:  # type: ignore[no-untyped-def]
    """Rewrite the record ``path`` with ``change(arrays, meta)`` applied (as a damaged or foreign file would be)."""
    from swim.data.npz import Record, write_record

    with Record(path) as rec:
        arrays, meta = {k: rec[k].copy() for k in rec.fields}, rec.meta
    change(arrays, meta)
    write_record(path, arrays, meta)


def _episodes(root: Path, n: int = 2, nan_in: int | None = None, task: str = "synthetic") -> Path:
    from swim.data.episodes import episode_paths
    from swim.synthetic.squares import write_episodes

    write_episodes(root, n, size=32)
    for i, path in enumerate(episode_paths(root)):
        _rewrite(path, lambda arrays, meta: meta.update(task=task))
        if i == nan_in:
            _rewrite(path, lambda arrays, meta: arrays["actions"].__setitem__((0, 3), np.nan))
    return root


def test_finetune_on_bad_episodes_leaves_the_output_as_it_was(tmp_path: Path, capsys) -> None:
    eps = _episodes(tmp_path / "eps", n=3, nan_in=2)
    out = tmp_path / "out"
    rc = main(["worldmodel", "finetune", "--episodes", str(eps), "--out", str(out), "--preset", "debug", "--rewards", "none"])
    err = capsys.readouterr().err
    assert rc == 2 and "episode_000002.npz" in err and "NaN" in err and not out.exists()
    truncated = eps / "episode_000001.npz"
    truncated.write_bytes(truncated.read_bytes()[:1000])
    out.mkdir()
    rc = main(["worldmodel", "finetune", "--episodes", str(eps), "--out", str(out), "--preset", "debug", "--rewards", "none"])
    assert rc == 2 and "episode_000001.npz" in capsys.readouterr().err and os.listdir(out) == []


def test_a_truncated_init_checkpoint_is_one_line_before_any_output(tmp_path: Path, capsys) -> None:
    from swim.training import checkpoint as ckpt
    from swim.worldmodel.config import WorldModelJobConfig
    from swim.worldmodel.model import WorldModel

    job = WorldModelJobConfig.preset("debug")
    init = tmp_path / "init" / "checkpoint"
    ckpt.save(init, config=job, model=WorldModel(job.model))
    weights = init / ckpt.WEIGHTS
    weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    eps = _episodes(tmp_path / "eps")
    out = tmp_path / "out"
    rc = main(["worldmodel", "finetune", "--episodes", str(eps), "--init", str(init.parent), "--out", str(out),
               "--preset", "debug", "--rewards", "none"])
    err = capsys.readouterr().err
    assert rc == 2 and str(weights) in err and "Traceback" not in err and err.count("\n") == 1 and not out.exists()


def test_deploy_with_a_truncated_world_model_is_one_line(tmp_path: Path, capsys) -> None:
    from swim.training import checkpoint as ckpt
    from swim.worldmodel.config import WorldModelJobConfig
    from swim.worldmodel.model import WorldModel

    job = WorldModelJobConfig.preset("debug")
    model = tmp_path / "wm" / "checkpoint"
    ckpt.save(model, config=job, model=WorldModel(job.model))
    weights = model / ckpt.WEIGHTS
    weights.write_bytes(weights.read_bytes()[:100])
    eps = _episodes(tmp_path / "eps", task="veggies")
    rc = main(["deploy", "--task", "veggies", "--world-model", str(model.parent), "--episodes", str(eps), "--trials", "1",
               "--preset", "debug", "--out", str(tmp_path / "trials")])
    err = capsys.readouterr().err
    assert rc == 2 and "model.safetensors" in err and "Traceback" not in err and not (tmp_path / "trials").exists()


def test_second_training_on_the_same_folder_is_refused(tmp_path: Path) -> None:
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {_SRC!r})
        from swim.data.lock import claim
        with claim({str(tmp_path / "out")!r}, "swim worldmodel finetune"):
            print("holding", flush=True)
            time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "holding"
        eps = _episodes(tmp_path / "eps")
        start = time.perf_counter()
        rc = main(["worldmodel", "finetune", "--episodes", str(eps), "--out", str(tmp_path / "out"), "--preset", "debug",
                   "--rewards", "none"])
        assert rc == 2 and time.perf_counter() - start < 60
    finally:
        proc.kill()
        proc.wait()


#: every command that writes one file (or a folder it does not claim otherwise), with the output it holds
_SINGLE_OUTPUTS = [
    (["affordance", "overlay", "--model", "M", "--task", "cabinet", "--out", "{out}"], "x.png"),
    (["extract", "overlay", "--clips", "C", "--out", "{out}"], "x.png"),
    (["humanvideo", "montage", "--root", "R", "--narration-id", "P01_01_0", "--out", "{out}"], "x.png"),
    (["worldmodel", "rollout", "--model", "M", "--episodes", "E", "--out", "{out}"], "x.png"),
    (["detector", "detect", "--detector", "D", "--task", "cabinet", "--out", "{out}"], "x.png"),
    (["diagnose", "--run", "RUN", "--out", "{out}"], "funnel.json"),
    (["calibrate", "--out", "{out}"], "extrinsics.json"),
    (["sim", "render", "--task", "cabinet", "--out", "{out}"], "render"),
]


@pytest.mark.parametrize("argv, name", _SINGLE_OUTPUTS, ids=[" ".join(a[:2]) for a, _ in _SINGLE_OUTPUTS])
def test_a_second_writer_of_a_single_output_is_refused_in_one_line(tmp_path: Path, capsys, argv, name) -> None:
    out = tmp_path / name
    folder = name == "render"
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {_SRC!r})
        from swim.data.lock import claim, claim_file
        with {"claim" if folder else "claim_file"}({str(out)!r}, "first writer"):
            print("holding", flush=True)
            time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "holding"
        assert main([a.format(out=out) for a in argv]) != 0
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"{out}: in use by `first writer` (pid {proc.pid}" in err[0]
        assert not out.exists() or folder  # the refused command wrote nothing
    finally:
        proc.kill()
        proc.wait()


def test_a_single_file_claim_leaves_nothing_behind(tmp_path: Path) -> None:
    from swim.atomic import atomic_write_text
    from swim.data.lock import claim_file, file_lock

    out = tmp_path / "new" / "x.json"
    with pytest.raises(RuntimeError):
        with claim_file(out, "test"):
            assert file_lock(out).exists()
            raise RuntimeError("failed before writing")
    assert not (tmp_path / "new").exists()  # the folder it created is gone again
    with claim_file(out, "test"):
        with claim_file(out, "nested"):  # a command and the library function it calls
            atomic_write_text(out, "{}\n")
    assert os.listdir(out.parent) == ["x.json"]
    with pytest.raises(OutputError, match="is a folder"):
        with claim_file(tmp_path, "test"):
            pass
