"""``swim run --estimate``: the probes cut every amount of work and double one group at a time, the fit recovers a
linear cost exactly, the probes of the debug preset run the real stages and leave nothing behind."""

from __future__ import annotations

import os

import pytest

from swim.cli.main import main
from swim.eval import estimate as E
from swim.eval.run_config import RunConfig

QUICK, MEDIUM, DEBUG = (RunConfig.preset(p) for p in ("quick", "medium", "debug"))


def test_the_probes_cut_every_amount_and_double_one_group_alone():
    base = E.probe_config(MEDIUM, None)
    assert (base.human_clips, base.episodes_per_task, base.trials, base.affordance.train.steps) == (10, 3, 2, 8)
    assert base.finetune.iterations == base.pretrain.train.iterations == base.continual_iterations == 1
    assert (base.detector.train.steps, base.detector.train.worlds_per_task) == (20, 3)  # 100 worlds x 20 / 600 steps
    for group in E.GROUPS:
        probe = E.probe_config(MEDIUM, group)
        for g in E.GROUPS:
            for name in E.PROBES[g]:
                assert E.get(probe, name) == E.get(base, name) * (2 if g == group else 1), (group, name)
    # sizes stay the preset's own
    assert base.pretrain.model == MEDIUM.pretrain.model and base.finetune.batch_size == MEDIUM.finetune.batch_size
    assert base.agent == MEDIUM.agent and base.tasks == MEDIUM.tasks and base.continual_rounds == MEDIUM.continual_rounds
    # never above the run's own amounts: debug's 10 clips and 2 trials are its probes', its 2 x 3 W steps too
    small = E.probe_config(DEBUG, "human video")
    assert small == E.probe_config(DEBUG, None) and small.human_clips == 10 and small.trials == 2
    assert E.training_steps("finetune-cabinet", E.probe_config(DEBUG, "training steps")) == 6


def test_training_steps_name_each_stage_s_own_schedule():
    assert E.training_steps("finetune-franka", MEDIUM) == 60 * 25  # joint: 20 iterations x 3
    assert E.training_steps("mbrl-cabinet", MEDIUM) == 20 * 25
    assert E.training_steps("round2-finetune-stretch", MEDIUM) == 1 * 25
    assert E.training_steps("finetune-stretch-head-can", MEDIUM) == MEDIUM.head.steps
    assert E.training_steps("pretrain", MEDIUM) == 24 * 25
    for stage in ("deploy-swim-can", "collect-knife", "rewards-collect-can", "round1-deploy-swim-can", "humanvideo"):
        assert E.training_steps(stage, MEDIUM) is None


STAGES = ("humanvideo", "affordance", "detector", "pretrain", "collect-cabinet", "rewards-collect-cabinet",
          "finetune-franka", "mbrl-cabinet", "finetune-stretch-head-can", "deploy-swim-cabinet", "practice-swim-can",
          "round1-finetune-franka", E.REST)


def _cost(stage: str, c: RunConfig) -> tuple[float, int]:
    """A made-up cost linear in every amount: 2 s + 0.5 s a training step + 0.3 s a clip + 1.5 s an episode + 4 s a
    trial, for what the stage has; memory 1 GiB + 50 MiB an episode."""
    steps = E.training_steps(stage, c)
    seconds = 2.0 + 0.5 * (steps or 0)
    if stage in ("humanvideo", "affordance", "pretrain"):
        seconds += 0.3 * c.human_clips
    if stage.startswith(("collect", "rewards", "finetune", "mbrl", "round1-finetune", "deploy", "practice")):
        seconds += 1.5 * c.episodes_per_task
    if stage.startswith(("deploy", "practice")):
        seconds += 4.0 * c.trials
    if stage == E.REST:  # the report's pictures: a rollout per trial
        seconds += 0.1 * c.trials
    return seconds, (1 << 30) + (50 << 20) * c.episodes_per_task


@pytest.mark.parametrize("config", [QUICK, MEDIUM, RunConfig.preset("paper")], ids=["quick", "medium", "paper"])
def test_the_fit_recovers_a_linear_cost_exactly(config):
    configs = {None: E.probe_config(config, None), **{g: E.probe_config(config, g) for g in E.GROUPS}}
    probes = {k: {"seconds": {s: _cost(s, c)[0] for s in STAGES}, "memory": {s: _cost(s, c)[1] for s in STAGES}}
              for k, c in configs.items()}
    e = E.fit(config, probes, configs, "x", seeds=3)
    for s in e.stages:
        want_s, want_m = _cost(s.name, config)
        assert s.seconds == pytest.approx(want_s) and s.peak_memory == pytest.approx(want_m, rel=1e-6), s.name
    assert [s.name for s in e.stages] == list(STAGES)  # in the order the stages ran
    assert e.seconds == pytest.approx(3 * sum(_cost(s, config)[0] for s in STAGES))


def test_a_stage_that_would_not_fit_is_named():
    configs = {k: E.probe_config(QUICK, k) for k in (None, *E.GROUPS)}
    probes = {k: {"seconds": {"pretrain": 1.0}, "memory": {"pretrain": 10 << 30 if k == "robot episodes" else 1 << 30}}
              for k in configs}
    e = E.fit(QUICK, probes, configs, "quick")
    assert e.stages[0].peak_memory > e.machine_memory > 0 and e.too_big() == e.stages
    assert "WILL NOT FIT" in E.describe(e) and "will not fit in" in E.describe(e)


def test_estimate_refuses_the_robot_data_curve(capsys):
    assert main(["run", "--estimate", "--robot-episodes", "5,10"]) != 0
    assert "--estimate estimates one run" in capsys.readouterr().err


@pytest.mark.slow
def test_the_debug_estimate_runs_the_real_stages_and_writes_no_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "tmp"))
    os.mkdir(tmp_path / "tmp")
    assert main(["run", "--preset", "debug", "--estimate"]) == 0
    out = capsys.readouterr().out
    assert os.listdir(tmp_path) == ["tmp"]  # no run folder
    assert not [p for p in os.listdir(tmp_path / "tmp") if p.startswith("swim-estimate-")]  # the probes are removed
    stages = [line.split()[0] for line in out.splitlines()[2:] if line.split() and line.split()[1][0].isdigit()]
    for stage in ("humanvideo", "affordance", "detector", "pretrain", "collect-cabinet", "finetune-franka",
                  "deploy-swim-drawer", "round1-finetune-stretch"):
        assert stage in stages
    assert "total" in out and "every stage fits" in out
