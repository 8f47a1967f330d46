"""swim.agents: collection with G (structure, resume after a kill, CLI), reward labels, filtered BC end to end."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")

from swim import actions as A  # noqa: E402
from swim.affordance import AffordanceConfig, AffordanceModel  # noqa: E402
from swim.agents.policy import AffordancePolicy, collect_episodes  # noqa: E402
from swim.data.episodes import EpisodeDataset  # noqa: E402
from swim.training import checkpoint  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def tiny_g():
    torch.manual_seed(0)
    cfg = AffordanceConfig.preset("debug")
    return AffordanceModel(cfg.model).eval(), cfg


def test_affordance_policy_structure(observe_boxes):
    from swim.sim.env import SwimEnv

    policy = AffordancePolicy(tiny_g())
    assert policy.needs_detector  # G looks at the learned detector's box by default
    env = SwimEnv("cabinet")
    try:
        for seed in range(3):
            obs = observe_boxes(env, env.reset(seed=seed)[0])
            acts = policy.plan(env, obs, np.random.default_rng(seed))
            modes = acts[:, 0]
            n0 = int((modes == 0).sum())
            assert 3 <= n0 <= 4 and 6 <= len(acts) - n0 <= 10
            assert np.all(modes[:n0] == 0) and np.all(modes[n0:] == 1)  # affordance first, then Cartesian
            A.validate(acts, env.robot_spec)
            # the grasp depth is read from the depth image at the grasp pixel, plus the gripper's offset behind it
            H, W = obs["depth"].shape
            r, c = int(acts[0, 4] * H), int(acts[0, 3] * W)
            assert acts[0, 5] == pytest.approx(obs["depth"][r, c] + env.robot_spec.grasp_depth_offset, abs=1e-4)
    finally:
        env.close()


class _Killed(RuntimeError):
    pass


class _KillAt:
    """The affordance policy, 'killed' (raising) when it plans episode ``at``."""

    name = "affordance"

    def __init__(self, inner, at):
        self.inner, self.at, self.calls = inner, at, 0
        self.needs_detector, self.region = inner.needs_detector, inner.region

    def plan(self, env, obs, rng):
        if self.calls == self.at:
            raise _Killed("killed")
        self.calls += 1
        return self.inner.plan(env, obs, rng)


def test_collection_resumes_after_kill(tmp_path, debug_detector):
    g = tiny_g()
    with pytest.raises(_Killed):
        collect_episodes("drawer", _KillAt(AffordancePolicy(g), 2), 3, tmp_path / "a", seed=5, detector=debug_detector)
    assert len(EpisodeDataset(tmp_path / "a")) == 2  # finished episodes kept
    s = collect_episodes("drawer", AffordancePolicy(g), 3, tmp_path / "a", seed=5, detector=debug_detector)
    assert s["episodes"] == 3 and s["new"] == 1 and s["successes"] == sum(e.success for e in EpisodeDataset(tmp_path / "a"))
    assert s["contact_rate"] == np.mean([e.info["contact"] for e in EpisodeDataset(tmp_path / "a")])
    collect_episodes("drawer", AffordancePolicy(g), 3, tmp_path / "b", seed=5, detector=debug_detector)
    for x, y in zip(EpisodeDataset(tmp_path / "a"), EpisodeDataset(tmp_path / "b")):
        assert x.seed == y.seed and np.array_equal(x.actions, y.actions) and np.array_equal(x.rgb, y.rgb)
    with pytest.raises(ValueError, match="another run"):
        collect_episodes("cabinet", AffordancePolicy(g), 4, tmp_path / "a", seed=5, detector=debug_detector)


def test_collect_cli_affordance_policy(tmp_path, debug_detector_dir):
    model, cfg = tiny_g()
    checkpoint.save(tmp_path / "G", config=cfg, model=model)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MUJOCO_GL": "egl"}
    cmd = [sys.executable, "-m", "swim", "collect", "--task", "can", "--policy", "affordance", "--affordance", str(tmp_path / "G"),
           "--episodes", "2", "--out", str(tmp_path / "ep"), "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode != 0 and "needs --detector DIR" in out.stderr  # the default region boxes from pixels
    cmd += ["--detector", str(debug_detector_dir)]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout)["episodes"] == 2
    assert all(m["policy"] == "affordance" for m in (EpisodeDataset(tmp_path / "ep").meta(i) for i in range(2)))
    bad = subprocess.run(cmd[:7] + ["random", "--affordance", str(tmp_path / "G"), "--episodes", "1", "--out", str(tmp_path / "x")],
                         capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode != 0 and "--affordance DIR goes with --policy affordance" in bad.stderr


@pytest.fixture(scope="module")
def backend():
    from swim.features import make_backend

    return make_backend("efficientnet_lite0", input_size=64)


@pytest.fixture(scope="module")
def mixed_rd(tmp_path_factory):
    """R_D of cabinet: 3 random episodes (seeds 0-2) and the oracle's episode of seed 3."""
    from swim.sim.rollout import make_policy

    root = tmp_path_factory.mktemp("rd")
    collect_episodes("cabinet", make_policy("random"), 3, root / "random", seed=0)
    collect_episodes("cabinet", make_policy("oracle"), 1, root / "oracle", seed=3)
    return [root / "random", root / "oracle"]


def test_reward_labels_measure_progress(mixed_rd, backend, tmp_path):
    from swim.agents.rewards import compute_labels, load_labels, reward_fn
    from swim.worldmodel.data import EpisodeSequences, collate

    path = compute_labels(mixed_rd, backend, tmp_path)
    labels = load_labels(path, mixed_rd)
    data = EpisodeDataset(*mixed_rd)
    assert [len(r.distance) for r in labels] == [data[i].rgb.shape[0] for i in range(len(data))]
    oracle = labels[3].distance
    assert data[3].success and oracle[-1] < 0.05 < oracle[0]  # the oracle ends at the goal image of its own world
    assert all(r.distance.min() >= 0 for r in labels)
    # each label's goal image is the one of its episode's world: the oracle's last frame, and not another world's
    last = data[3].rgb[-1].astype(float)
    assert np.abs(labels[3].goal - last).mean() < 0.5 * np.abs(labels[0].goal - last).mean()
    src = EpisodeSequences([str(r) for r in mixed_rd], 16, 6, reward_fn(labels))
    batch = collate([src.load(i, np.random.default_rng(i)) for i in range(4)])
    assert batch["reward"].shape == batch["mask"].shape and batch["reward_mask"].any()
    assert batch["goal"].shape == (4, 3, 16, 16)
    with pytest.raises(ValueError, match="not the"):
        load_labels(path, mixed_rd[:1])


def test_bc_affordance_replays_the_best_trajectory(mixed_rd, backend):
    """Filtered BC with top-1: ranks the oracle episode first (its frames reach the goal) and replays it: success."""
    from swim.agents.deploy import run_trials, task_episodes
    from swim.agents.swim_agent import AgentConfig, BCAffordanceAgent, DeployError

    cfg = AgentConfig.preset("debug").with_overrides({"planning.top_trajectories": "1", "plan_length": "10"})
    agent = BCAffordanceAgent(backend, task_episodes([str(r) for r in mixed_rd], "cabinet"), cfg)
    res = run_trials(agent, "cabinet", 1, seed=3)
    assert res.episodes[0].success, res.summary()
    assert res.summary()["success_rate"] == 1.0 and res.summary()["trials"] == 1
    # it executes one sample: asked to replan after every step, it says so instead of repeating its first action
    with pytest.raises(DeployError, match="plans once"):
        run_trials(agent, "cabinet", 1, seed=3, closed_loop=True)
    # a closed-loop preset (quick, medium) is the agents' that replan: BC under it still executes its one sample
    under = BCAffordanceAgent(backend, task_episodes([str(r) for r in mixed_rd], "cabinet"), cfg.with_overrides({"closed_loop": "true"}))
    assert not run_trials(under, "cabinet", 1, seed=3).summary()["closed_loop"]


def test_cli_finetune_trains_the_reward_head_on_goal_distances(mixed_rd, tmp_path, capsys):
    """`swim worldmodel finetune` labels the episodes' goal distances (cached in OUT/rewards.npz) and trains the head."""
    from swim.cli.main import main
    from swim.training.metrics import read_metrics

    out = tmp_path / "W"
    args = ["worldmodel", "finetune", "--episodes", *map(str, mixed_rd), "--out", str(out), "--preset", "debug"]
    assert main(args) == 0
    capsys.readouterr()
    assert (out / "rewards.npz").is_file()
    losses = [m["train/loss/reward"] for m in read_metrics(out)]
    assert losses and all(v > 0 for v in losses)
    without = tmp_path / "W0"
    assert main(args[:-4] + ["--out", str(without), "--preset", "debug", "--rewards", "none"]) == 0
    assert not (without / "rewards.npz").exists()
    assert all(m["train/loss/reward"] == 0 for m in read_metrics(without))
