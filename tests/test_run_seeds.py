"""swim run --seeds: the run's seed reaches every part, results pool over seeds, the CLI checks its seeds."""

import json
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from swim.cli.main import main  # noqa: E402
from swim.eval.run_config import RunConfig  # noqa: E402
from swim.eval.seeds import aggregate, plot_per_seed, run_seeds  # noqa: E402


def test_the_run_seed_reaches_the_training_seeds():
    base = RunConfig.preset("debug")
    assert base.seeded() == base  # seed 0: the parts' own seeds
    s = base.with_overrides({"seed": "3"}).seeded()
    assert (s.affordance.train.seed, s.pretrain.train.seed, s.finetune.seed) == (3, 3, 3)
    assert s.agent == base.agent and s.tasks == base.tasks


def result(rates: dict[str, int], trials: int = 4, rounds: tuple[float, ...] = (0.25, 0.5)) -> dict:
    def task(k: int) -> dict:
        return {"robot": "franka", "trials": trials, "successes": k, "success_rate": k / trials, "ci95": [0, 1],
                "plan_seconds_median": 0.1}
    return {"tasks": {t: task(k) for t, k in rates.items()},
            "baselines": {"bc_affordance": {t: task(trials - k) for t, k in rates.items()}},
            "continual": [{"round": i, "success_rate": r, "per_task": {t: r for t in rates}} for i, r in enumerate(rounds)],
            "settings": {"seed": 0, "trials": trials}, "timings": {"total_this_invocation": 1.0},
            "machine": {"cpu": "AMD EPYC (family 26 model 2)", "torch_threads": 1}}


def test_aggregate_pools_trials_and_keeps_every_seed():
    agg = aggregate({0: result({"cabinet": 1, "drawer": 4}), 5: result({"cabinet": 3, "drawer": 4}, rounds=(0.75, 0.25))})
    cab = agg["tasks"]["cabinet"]
    assert (cab["trials"], cab["successes"], cab["success_rate"]) == (8, 4, 0.5)
    assert cab["per_seed"] == [0.25, 0.75] and cab["seed_std"] == pytest.approx(0.3535534)
    assert 0 < cab["ci95"][0] < 0.5 < cab["ci95"][1] < 1
    assert agg["tasks"]["drawer"]["seed_std"] == 0.0 and agg["tasks"]["drawer"]["success_rate"] == 1.0
    assert agg["baselines"]["bc_affordance"]["cabinet"]["per_seed"] == [0.75, 0.25]
    assert agg["mean_per_seed"]["swim"] == [0.625, 0.875]
    assert [r["success_rate"] for r in agg["continual"]] == [0.5, 0.375] and agg["continual"][0]["per_seed"] == [0.25, 0.75]
    assert agg["seeds"] == {"runs": [0, 5], "folders": ["seed-0", "seed-5"]} and "seed" not in agg["settings"]
    assert "0.62" in agg["summary"] and "0.88" in agg["summary"]
    assert agg["machine"]["5"]["cpu"] == "AMD EPYC (family 26 model 2)"  # where each seed ran (seeds may run apart)


def test_aggregate_pools_the_rounds_paired_trials():
    """Round 1 against round 0, trial by trial in the same worlds: the seeds' gains and losses add up."""
    runs = {}
    for seed, (gained, lost) in {0: (3, 1), 1: (2, 0)}.items():
        r = result({"cabinet": 2, "drawer": 2})
        r["continual"][0]["practice"] = {"success_rate": 0.5, "per_task": {"cabinet": 0.5, "drawer": 0.5}}
        r["continual"][1]["paired"] = {"cabinet": {"gained": gained, "lost": lost}, "drawer": {"gained": 0, "lost": 0}}
        runs[seed] = r
    rounds = aggregate(runs)["continual"]
    assert rounds[1]["paired"]["gained"] == 5 and rounds[1]["paired"]["lost"] == 1
    assert rounds[1]["paired"]["sign_test_p"] == pytest.approx(2 * 7 / 64)
    assert rounds[0]["practice"]["per_seed"] == [0.5, 0.5] and "paired" not in rounds[0]


def _quality(hits: int, objects: int, error: float) -> dict:
    q = {"hit_rate": hits / objects, "mean_iou": 0.8, "centre_error": error, "objects": objects}
    return {**{k: v for k, v in q.items() if k != "mean_iou"}, "per_task": {"cabinet": q}}


def test_aggregate_pools_the_detectors_quality_by_objects(tmp_path):
    """Each seed's held-out box quality weighs by its objects; the page shows it per task and per seed."""
    runs = {0: {**result({"cabinet": 1}), "detector": _quality(9, 10, 0.01)},
            1: {**result({"cabinet": 2}), "detector": _quality(10, 30, 0.03)}}
    det = aggregate(runs)["detector"]
    assert det["hit_rate"] == pytest.approx(19 / 40) and det["centre_error"] == pytest.approx(0.025) and det["objects"] == 40
    assert "mean_iou" not in det and det["per_task"]["cabinet"]["mean_iou"] == pytest.approx(0.8)
    assert det["per_seed"]["1"]["hit_rate"] == pytest.approx(1 / 3)
    assert "held-out hit rate 0.47 at IoU >= 0.5" in aggregate(runs)["summary"]
    from swim.eval.report import write_report

    page = write_report(tmp_path, aggregate(runs)).read_text()
    assert '<table id="detector">' in page and "<td>seed 1, every task</td><td>30</td><td>0.33</td>" in page
    assert aggregate({0: runs[0], 1: result({"cabinet": 2})})["detector"] == {}  # a seed without a detector
    assert '<table id="detector">' not in write_report(tmp_path / "none", aggregate({0: result({"cabinet": 1})})).read_text()


def test_aggregate_refuses_runs_of_other_tasks(tmp_path):
    with pytest.raises(ValueError, match="seed 1 has no swim result for task 'drawer'"):
        aggregate({0: result({"cabinet": 1, "drawer": 2}), 1: result({"cabinet": 1})})
    with pytest.raises(ValueError, match="at least one seed"):
        aggregate({})
    agg = aggregate({0: result({"cabinet": 1}), 1: result({"cabinet": 2})})
    assert plot_per_seed(agg, tmp_path / "p.png").stat().st_size > 1000


def test_the_report_page_lists_every_seed(tmp_path):
    from swim.eval.report import write_report

    page = write_report(tmp_path, aggregate({0: result({"cabinet": 1}), 1: result({"cabinet": 2})})).read_text()
    assert "<th>per seed</th>" in page and "<td>0.25, 0.50</td>" in page


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "0,x"], "give integers separated by commas"),
    (["--seeds", "0,1", "--set", "seed=2"], "with --seeds only"),
    (["--seeds", "1,1"], "give distinct seeds"),
])
def test_cli_checks_the_seeds(tmp_path, capsys, argv, message):
    assert main(["run", "--preset", "debug", "--out", str(tmp_path / "r"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r" / "seed-1").exists()


@pytest.mark.slow
def test_two_seeds_end_to_end(tmp_path):
    cfg = RunConfig.preset("debug").with_overrides({"tasks": "drawer", "agents": "swim", "continual_rounds": "0"})
    page = run_seeds(cfg, [0, 1], tmp_path, log=lambda m: None)
    res = json.loads((tmp_path / "report" / "results.json").read_text())
    per_seed = [json.loads((tmp_path / f"seed-{s}" / "report" / "results.json").read_text()) for s in (0, 1)]
    assert res["tasks"]["drawer"]["per_seed"] == [r["tasks"]["drawer"]["success_rate"] for r in per_seed]
    assert [r["seeds"]["training"]["pretrain"] for r in per_seed] == [0, 1]
    assert page.is_file() and (tmp_path / "report" / "success_per_seed.png").is_file()
    assert res["stand_ins"] == per_seed[0]["stand_ins"] and "from the camera's pixels" in res["summary"]
    # a rerun resumes every stage of both seeds
    logs = []
    run_seeds(cfg, [0, 1], tmp_path, log=logs.append)
    stages = [m for m in logs if m.startswith("[stage]")]
    assert stages and all(m.endswith("s when it ran)") for m in stages), stages


def test_a_seeds_title_names_its_preset():
    from swim.agents.kinds import AGENTS
    from swim.eval.results import _preset_name

    medium = RunConfig.preset("medium")
    assert _preset_name(medium.with_overrides({"seed": "2"})) == "medium"  # --seeds 0,1,2 runs the preset in each seed
    assert _preset_name(medium.with_overrides({"seed": "1", "agents": ",".join(AGENTS)})) == "medium, --table1"
    assert _preset_name(medium.with_overrides({"trials": "3"})) == "custom"
