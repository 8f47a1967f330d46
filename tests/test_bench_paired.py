"""benchmarks/paired.py: two agents' trials compared world by world, pooled and split by robot, task and seed, on
run folders the test writes in swim run's layout (``seed-S/stages/deploy-<agent>-<task>/episodes``)."""

from __future__ import annotations

import dataclasses
import importlib
import json
from pathlib import Path

import pytest
from test_data_formats import make_episode

from swim.data.episodes import EpisodeWriter

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def paired(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    return importlib.import_module("paired")


def _trials(run: Path, seed: int, agent: str, task: str, wins: list[bool]) -> None:
    stage = run / f"seed-{seed}" / "stages" / f"deploy-{agent}-{task}"
    writer = EpisodeWriter(stage / "episodes")
    for i, won in enumerate(wins):
        writer.append(dataclasses.replace(make_episode(i), task=task, seed=100000 + i, success=won))
    (stage / "stage.json").write_text(json.dumps({"summary": {}}))


def test_paired_counts_the_worlds_each_agent_wins(tmp_path, paired, capsys, monkeypatch):
    run = tmp_path / "run"
    _trials(run, 0, "swim", "cabinet", [True, True, False, True])
    _trials(run, 0, "mbrl_affordance", "cabinet", [True, False, False, False])
    _trials(run, 1, "swim", "drawer", [False, True])
    _trials(run, 1, "mbrl_affordance", "drawer", [True, True])
    _trials(run, 0, "mbrl_affordance_single", "cabinet", [True] * 4)  # another agent whose name extends the first's
    a, b = paired.outcomes(run, "swim"), paired.outcomes(run, "mbrl_affordance")
    assert len(b) == 6 and ("seed-0", "cabinet", 100001) in b and not b[("seed-0", "cabinet", 100001)]
    assert paired.compare(a, b) == "0.67 against 0.50, +2 -1, p = 1.000 (6 worlds)"
    assert paired.compare(a, b, lambda k: k[1] == "cabinet") == "0.75 against 0.25, +2 -0, p = 0.500 (4 worlds)"
    monkeypatch.setattr("sys.argv", ["paired.py", "--run", str(run), "--agents", "swim", "mbrl_affordance"])
    paired.main()
    out = capsys.readouterr().out
    assert "  franka: 0.75 against 0.25" in out and "  stretch: 0.50 against 1.00, +0 -1" in out
    assert "  seed-1: 0.50 against 1.00" in out
    with pytest.raises(SystemExit, match="no finished deploy-bc_pix-<task> stage"):
        paired.outcomes(run, "bc_pix")
