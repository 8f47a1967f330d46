"""swim diagnose: the success funnel replays proposals faithfully and agrees with the deployment it diagnoses."""

import json
import os

import numpy as np
import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")

from swim import actions as A  # noqa: E402
from swim.errors import UserError  # noqa: E402
from swim.eval.funnel import FunnelConfig, Replayer, auc, pool, spearman, table, task_funnel  # noqa: E402


def test_replayer_judges_the_oracle_and_a_still_robot():
    replay = Replayer("drawer", 64)
    try:
        replay.world.reset(3)
        good = replay(3, replay.task.oracle(replay.world))
        still = replay(3, np.stack([A.cartesian(np.zeros(3, np.float32))] * 3))
    finally:
        replay.close()
    assert good.success and good.contact and good.progress > 1.0
    assert not still.success and not still.contact and abs(still.progress) < 0.05


def test_auc_and_spearman():
    s = np.array([0.9, 0.8, 0.1, 0.2])
    assert auc(s, np.array([True, True, False, False])) == 1.0
    assert auc(s, np.array([False, False, True, True])) == 0.0
    assert auc(np.ones(4), np.array([True, False, True, False])) == 0.5  # ties count half
    assert auc(s, np.zeros(4, bool)) is None  # no success: undefined, not 0.5
    assert spearman(s, np.array([4.0, 3.0, 1.0, 2.0])) == pytest.approx(1.0)
    assert spearman(s, np.ones(4)) is None


@pytest.fixture(scope="module")
def run(tmp_path_factory, debug_detector_dir):
    """A finished one-task debug run's folder: config, G (untrained), R_D (3 random episodes), W (2 steps), the
    debug detector."""
    import shutil

    from swim.affordance import AffordanceModel
    from swim.agents.policy import collect_episodes
    from swim.eval.run_config import RunConfig
    from swim.sim.rollout import make_policy
    from swim.training import checkpoint
    from swim.worldmodel.data import EpisodeSequences
    from swim.worldmodel.train import train

    root = tmp_path_factory.mktemp("funnel")
    cfg = RunConfig.preset("debug").with_overrides({"tasks": "cabinet", "episodes_per_task": "3"})
    cfg.save(root / "config.json")
    st = root / "stages"
    collect_episodes("cabinet", make_policy("random"), 3, st / "collect-cabinet", seed=0)
    torch.manual_seed(0)
    checkpoint.save(st / "affordance", config=cfg.affordance, model=AffordanceModel(cfg.affordance.model))
    job = cfg.finetune_job().with_overrides({"train.iterations": "1", "train.batches_per_iteration": "2"})
    train(job, EpisodeSequences([str(st / "collect-cabinet")], job.model.image_size, job.train.seq_len), st / "finetune-franka")
    shutil.copytree(debug_detector_dir, st / "detector")
    for name in ("collect-cabinet", "affordance", "finetune-franka", "detector"):
        (st / name / "stage.json").write_text(json.dumps({"key": {}, "summary": {}, "seconds": 0}))
    return root, cfg


def test_funnel_agrees_with_deployment(run, one_torch_thread):
    from swim.affordance import load
    from swim.agents.deploy import DEPLOY_SEED, build_agent, run_trials, task_episodes
    from swim.detection.learned import LearnedDetector

    root, cfg = run
    f = task_funnel(root, "cabinet", FunnelConfig(trials=2, top=3, random=4), log=lambda m: None)
    assert f["collection"]["episodes"] == 3 and f["collection"]["replay_mismatches"] == 0
    assert len(f["trials"]) == 2 and set(f["trials"][0]["variants"]) == {"default", "no_head"}
    for t in f["trials"]:
        assert t["gmm"]["n"] == 4 and t["affordance"]["n"] == 4
        assert set(t["real"]) == {"w_features", "label_space"}
        assert t["executed"] <= 4 + 4 + 2 * 3  # random picks and top-k overlap, each executed once
        assert t["population"] == cfg.agent.planning.population
        for v in t["variants"].values():
            assert 0.0 <= v["top"] <= 1.0 and v["plan_source"] in ("gmm", "affordance")
    # the plan the funnel scores is the plan `swim run` executes in the same world
    episodes = task_episodes([str(root / "stages" / "collect-cabinet")], "cabinet")
    agent = build_agent("swim", episodes, cfg.agent, world_model=str(root / "stages" / "finetune-franka"),
                        affordance=load(root / "stages" / "affordance"))
    res = run_trials(agent, "cabinet", 2, seed=DEPLOY_SEED + 1000 * cfg.seed, detector=LearnedDetector.load(root / "stages" / "detector"))
    assert [e.success for e in res.episodes] == [t["variants"]["default"]["plan"] for t in f["trials"]]
    replay = Replayer("cabinet", cfg.image_size)
    try:
        for e, t in zip(res.episodes, f["trials"]):
            assert replay(e.seed, e.actions).progress == pytest.approx(t["variants"]["default"]["plan_progress"])
    finally:
        replay.close()
    pooled = pool([f, f])
    assert pooled["summary"]["trials"] == 4
    md = table({"cabinet": pooled}, ["default", "no_head"])
    assert md.count("\n") == 2 and "| cabinet |" in md


def test_diagnose_cli(run, tmp_path, capsys):
    from swim.cli.commands.diagnose import parse_variants
    from swim.cli.main import main

    with pytest.raises(ValueError, match="NAME:KEY=VALUE"):
        parse_variants(["oops"])
    with pytest.raises(ValueError, match="taken"):
        parse_variants(["default:planning.iterations=1"])
    root, _ = run
    assert main(["diagnose", "--run", str(root), "--task", "nope"]) == 2
    assert "not among the run's tasks" in capsys.readouterr().err
    out = tmp_path / "f.json"
    code = main(["diagnose", "--run", str(root), "--trials", "1", "--top", "2", "--random", "2", "--out", str(out),
                 "--variant", "one_iter:planning.iterations=1", "--base", "planning.anchor_fraction=0.5"])
    assert code == 0
    res = json.loads(out.read_text())
    assert set(res["pooled"]["cabinet"]["summary"]["variants"]) == {"default", "no_head", "one_iter"}
    trial = res["per_seed"]["cabinet"][0]["trials"][0]
    assert trial["anchored"]["n"] == 2 and trial["gmm"]["n"] == 2  # half of the GMM's proposals on G's grasps
    assert "| cabinet |" in capsys.readouterr().out


def test_the_funnel_scores_with_the_chosen_agents_w(run, tmp_path, one_torch_thread):
    """--agent mbrl_affordance scores with the W from scratch (mbrl-<robot>), which this run lacks until it is made."""
    import shutil

    root, _ = run
    with pytest.raises(UserError, match="choose among swim, swim_single, mbrl_affordance"):
        task_funnel(root, "cabinet", FunnelConfig(trials=1, top=1, random=1), agent="bc_affordance", log=lambda m: None)
    copy = tmp_path / "run"
    shutil.copytree(root, copy, symlinks=True)
    with pytest.raises(FileNotFoundError, match="mbrl-franka: stage not finished"):
        task_funnel(copy, "cabinet", FunnelConfig(trials=1, top=1, random=1), agent="mbrl_affordance", log=lambda m: None)
    shutil.copytree(copy / "stages" / "finetune-franka", copy / "stages" / "mbrl-franka")
    f = task_funnel(copy, "cabinet", FunnelConfig(trials=1, top=1, random=1), agent="mbrl_affordance", log=lambda m: None)
    assert f["agent"] == "mbrl_affordance" and len(f["trials"]) == 1
