"""The agent folder (swim.agent): written by swim run and `swim agent export`, checked against its sha256 manifest,
deployed with `swim deploy --agent-dir` to the very actions of the run's own trials."""

import json
import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from swim.agent import load  # noqa: E402
from swim.agent.episodes import read_episodes, write_episodes  # noqa: E402
from swim.cli.main import main  # noqa: E402
from swim.data.episodes import EpisodeDataset  # noqa: E402
from swim.eval.export import export_agent as export  # noqa: E402
from swim.manifest import ManifestError, check_manifest, write_manifest  # noqa: E402


def _flip(path, at=None):
    data = bytearray(path.read_bytes())
    i = len(data) // 2 if at is None else at
    data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def test_manifest_finds_a_flipped_byte_a_truncated_and_a_missing_file(tmp_path):
    (tmp_path / "sub").mkdir()
    for name in ("a.bin", "sub/b.bin", "c.bin"):
        (tmp_path / name).write_bytes(bytes(range(256)) * 4)
    entries = write_manifest(tmp_path)
    assert set(entries) == {"a.bin", "sub/b.bin", "c.bin"} and check_manifest(tmp_path) == entries
    (tmp_path / "notes.txt").write_text("a user's note")  # files beside the listed ones are not checked
    check_manifest(tmp_path)
    _flip(tmp_path / "sub" / "b.bin")
    with pytest.raises(ManifestError, match=r"sub/b\.bin: its sha256 differs"):
        check_manifest(tmp_path)
    _flip(tmp_path / "sub" / "b.bin")
    (tmp_path / "a.bin").write_bytes(b"short")
    with pytest.raises(ManifestError, match=r"a\.bin: 5 bytes where manifest.json says 1024"):
        check_manifest(tmp_path)
    (tmp_path / "a.bin").unlink()
    with pytest.raises(ManifestError, match=r"a\.bin: missing"):
        check_manifest(tmp_path)
    for damaged in ("{", "[1]", '{"files": {"a.bin": {"size": 4}}}'):
        (tmp_path / "manifest.json").write_text(damaged)
        with pytest.raises(ManifestError, match="not a swim manifest"):
            check_manifest(tmp_path)
    (tmp_path / "manifest.json").unlink()
    with pytest.raises(ManifestError, match="manifest.json: missing"):
        check_manifest(tmp_path)


def test_episodes_round_trip_through_safetensors_and_json(debug_run, tmp_path):
    eps = list(EpisodeDataset(debug_run / "stages" / "collect-cabinet", debug_run / "stages" / "deploy-swim-cabinet" / "episodes"))
    assert {e.policy for e in eps} == {"affordance", "swim"}
    write_episodes(tmp_path / "cabinet", eps)
    back = read_episodes(tmp_path / "cabinet")
    for a, b in zip(eps, back):
        assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth) and np.array_equal(a.actions, b.actions)
        assert np.array_equal(a.intrinsics.to_array(), b.intrinsics.to_array())
        assert np.array_equal(a.extrinsics.T_base_cam, b.extrinsics.T_base_cam)
        assert (a.seed, a.policy, a.task, a.step_outcomes, a.success) == (b.seed, b.policy, b.task, b.step_outcomes, b.success)


def test_deploying_the_agent_folder_repeats_the_runs_trials_bit_for_bit(debug_run, tmp_path, capsys):
    agent = debug_run / "agent"
    trained = load(agent)
    assert trained.kind == "swim" and list(trained.tasks) == ["cabinet"] and trained.detector is not None
    assert trained.source["round"] == 0 and "Measured on" in trained.card
    files = {p.relative_to(agent).as_posix() for p in agent.rglob("*") if p.is_file()}
    assert all(f.endswith((".json", ".safetensors", ".md")) for f in files), files  # nothing to unpickle
    assert files - {"manifest.json"} == set(check_manifest(agent))
    trials = len(EpisodeDataset(debug_run / "stages" / "deploy-swim-cabinet" / "episodes"))
    args = ["deploy", "--agent-dir", str(agent), "--task", "cabinet", "--trials", str(trials), "--seed", "0"]
    assert main([*args, "--out", str(tmp_path / "again")]) == 0
    ran, again = (EpisodeDataset(p) for p in (debug_run / "stages" / "deploy-swim-cabinet" / "episodes", tmp_path / "again"))
    assert len(again) == len(ran) == trials
    for a, b in zip(ran, again):
        assert a.seed == b.seed and np.array_equal(a.actions, b.actions) and np.array_equal(a.rgb, b.rgb)
    # the flags the folder brings are refused beside it
    capsys.readouterr()
    assert main([*args, "--episodes", str(tmp_path / "again")]) == 2
    assert "leave out --episodes" in capsys.readouterr().err
    # a copy with one flipped byte in W's weights is refused in one line naming the file
    copy = export(debug_run, tmp_path / "copy")
    weights = next((copy / "world_models").glob("*/model.safetensors"))
    _flip(weights)
    assert main(["deploy", "--agent-dir", str(copy), "--task", "cabinet", "--trials", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(weights) in err and "sha256" in err


def test_export_refuses_what_it_cannot_pack(debug_run, tmp_path, capsys):
    with pytest.raises(Exception, match="exists and is not empty"):
        export(debug_run, debug_run / "agent")
    with pytest.raises(Exception, match="not a `swim run` folder"):
        export(tmp_path, tmp_path / "a")
    with pytest.raises(Exception, match=r"ran swim, not swim_single"):
        export(debug_run, tmp_path / "a", agent="swim_single")
    with pytest.raises(Exception, match=r"--round 1: .* rounds 0"):
        export(debug_run, tmp_path / "a", round_=1)
    assert not (tmp_path / "a").exists()
    assert main(["agent", "export", "--run", str(debug_run), "--out", str(tmp_path / "cli")]) == 0
    assert "swim deploy --agent-dir" in capsys.readouterr().out
    # a rerun of a finished run leaves an intact, up-to-date folder as it is, and rewrites a damaged one
    spec = tmp_path / "cli" / "agent.json"
    before = spec.stat().st_mtime_ns
    export(debug_run, tmp_path / "cli", replace=True)
    assert spec.stat().st_mtime_ns == before
    (tmp_path / "cli" / "README.md").unlink()
    export(debug_run, tmp_path / "cli", replace=True)
    assert (tmp_path / "cli" / "README.md").is_file() and spec.stat().st_mtime_ns != before
    assert main(["agent", "show", str(tmp_path / "cli"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["tasks"]["cabinet"]["robot"] == "franka"
    (tmp_path / "cli" / "agent.json").unlink()
    assert main(["agent", "show", str(tmp_path / "cli")]) == 2
    assert "not a swim agent folder" in capsys.readouterr().err


def test_swim_verify_checks_a_run_and_names_a_changed_file(debug_run, tmp_path, capsys):
    import shutil

    assert main(["verify", str(debug_run), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["folders"] > 5 and s["files"] > 20 and s["stages_without_manifest"] == []
    copy = tmp_path / "affordance"
    shutil.copytree(debug_run / "stages" / "affordance", copy)
    _flip(copy / "checkpoint" / "model.safetensors", at=-3)
    assert main(["verify", str(copy)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "model.safetensors: its sha256 differs" in err
