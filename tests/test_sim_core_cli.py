"""The sim commands end to end: swim tasks, swim sim oracle|render, swim collect (with resume)."""

from __future__ import annotations

import json
from pathlib import Path

import swim.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

import numpy as np
import pytest
from PIL import Image

from swim.cli.main import main
from swim.data.episodes import EpisodeDataset


@pytest.fixture(autouse=True)
def quiet(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SWIM_PROGRESS", "0")


def test_tasks_lists_every_registered_task(capsys: pytest.CaptureFixture) -> None:
    assert main(["tasks", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    by_name = {r["task"]: r for r in rows}
    for name in ("cabinet", "veggies", "knife"):
        assert by_name[name]["robot"] == "franka" and by_name[name]["description"]


def test_sim_oracle_json(capsys: pytest.CaptureFixture) -> None:
    assert main(["sim", "oracle", "--task", "knife", "--episodes", "2", "--seed", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["task"] == "knife" and out["episodes"] == 2
    assert out["success_rate"] == 1.0 and out["seconds_per_episode"] > 0


def test_sim_oracle_unknown_task_is_a_clean_error(capsys: pytest.CaptureFixture) -> None:
    assert main(["sim", "oracle", "--task", "fridge", "--episodes", "1"]) == 2
    assert "unknown task 'fridge'" in capsys.readouterr().err


def test_sim_render_writes_three_pictures(tmp_path: Path) -> None:
    assert main(["sim", "render", "--task", "veggies", "--seed", "2", "--out", str(tmp_path), "--image-size", "64"]) == 0
    imgs = {n: np.asarray(Image.open(tmp_path / n)) for n in ("rgb.png", "depth.png", "goal.png")}
    assert imgs["rgb.png"].shape == (64, 64, 3) and imgs["depth.png"].shape == (64, 64)
    assert imgs["goal.png"].shape == (64, 64, 3)
    assert np.abs(imgs["goal.png"].astype(int) - imgs["rgb.png"]).mean() > 1.0


def test_collect_appends_resumes_and_refuses_a_mismatched_run(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "eps"
    assert main(["collect", "--task", "veggies", "--policy", "random", "--episodes", "2", "--out", str(out), "--seed", "10"]) == 0
    first = EpisodeDataset(out)[1]
    # resume to 3 episodes: the first two are kept as they were, the third uses seed 12
    assert main(["collect", "--task", "veggies", "--policy", "random", "--episodes", "3", "--out", str(out), "--seed", "10"]) == 0
    ds = EpisodeDataset(out)
    assert len(ds) == 3 and [ds.meta(i)["seed"] for i in range(3)] == [10, 11, 12]
    assert np.array_equal(ds[1].rgb, first.rgb)
    # the same third episode as a fresh run from seed 12 gives
    fresh = tmp_path / "fresh"
    assert main(["collect", "--task", "veggies", "--policy", "random", "--episodes", "1", "--out", str(fresh), "--seed", "12"]) == 0
    assert np.array_equal(EpisodeDataset(fresh)[0].actions, ds[2].actions)
    assert np.array_equal(EpisodeDataset(fresh)[0].rgb, ds[2].rgb)
    capsys.readouterr()
    assert main(["collect", "--task", "veggies", "--policy", "oracle", "--episodes", "4", "--out", str(out), "--seed", "10"]) == 2
    assert "policy" in capsys.readouterr().err


def test_collect_oracle_episodes_are_successful(tmp_path: Path) -> None:
    out = tmp_path / "oracle"
    assert main(["collect", "--task", "cabinet", "--policy", "oracle", "--episodes", "1", "--out", str(out)]) == 0
    ep = EpisodeDataset(out)[0]
    assert ep.success and ep.policy == "oracle" and ep.robot == "franka" and ep.task == "cabinet"
    assert ep.step_outcomes[0] == "ok"


def test_collect_passes_policy_arguments_and_rejects_unknown_ones(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "eps"
    args = ["collect", "--task", "knife", "--policy", "random", "--episodes", "1", "--out", str(out)]
    assert main(args + ["--policy-arg", "n_affordance=4", "--policy-arg", "n_cartesian=10"]) == 0
    assert EpisodeDataset(out)[0].length == 14
    capsys.readouterr()
    assert main(args + ["--episodes", "2", "--policy-arg", "wings=2"]) == 2
    assert "bad arguments" in capsys.readouterr().err
