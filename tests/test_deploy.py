"""swim deploy: SWIM planning through a real (tiny) W and G, trials, closed loop, the CLI end to end, clear errors."""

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
from swim.agents.deploy import build_agent, run_trials, task_episodes  # noqa: E402
from swim.agents.policy import collect_episodes  # noqa: E402
from swim.agents.swim_agent import AgentConfig, DeployError  # noqa: E402
from swim.camera import deproject  # noqa: E402
from swim.training import checkpoint  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """R_D (3 random cabinet episodes), an untrained debug G on disk, a debug W fine-tuned for 2 steps with reward labels."""
    from swim.agents.rewards import EpisodeLabels, reward_fn
    from swim.sim.rollout import make_policy
    from swim.worldmodel.config import WorldModelJobConfig
    from swim.worldmodel.data import EpisodeSequences
    from swim.worldmodel.train import train

    root = tmp_path_factory.mktemp("deploy")
    collect_episodes("cabinet", make_policy("random"), 3, root / "rd", seed=0)
    torch.manual_seed(0)
    gcfg = AffordanceConfig.preset("debug")
    checkpoint.save(root / "G", config=gcfg, model=AffordanceModel(gcfg.model))
    job = WorldModelJobConfig.preset("debug").with_overrides({"train.iterations": "1", "train.batches_per_iteration": "2"})
    rd = task_episodes([str(root / "rd")], "cabinet")
    labels = [EpisodeLabels(np.linspace(1.0, 0.5, len(e.rgb)).astype(np.float32), e.rgb[-1]) for e in rd]
    train(job, EpisodeSequences([str(root / "rd")], job.model.image_size, job.train.seq_len, reward_fn(labels)), root / "W")
    return root


def _agent(setup, **over):
    from swim.affordance import load

    cfg = AgentConfig.preset("debug").with_overrides(over)
    return build_agent("swim", task_episodes([str(setup / "rd")], "cabinet"), cfg, world_model=str(setup / "W"),
                       affordance=load(setup / "G")).keep_pictures()


def test_swim_plan_composition(setup, observe_boxes):
    from swim.sim.env import SwimEnv

    agent = _agent(setup)
    cfg = agent.config
    env = SwimEnv("cabinet")
    try:
        obs = observe_boxes(env, env.reset(seed=7)[0])
        p = agent.plan(obs, env.goal_image(), env.robot_spec, seed=7)
        again = agent.plan(obs, env.goal_image(), env.robot_spec, seed=7)
        with pytest.raises(DeployError, match="goal image of size 32x32 but the camera gives 64x64"):
            agent.plan(obs, env.goal_image()[::2, ::2], env.robot_spec, seed=7)
    finally:
        env.close()
    assert p.actions.shape == (cfg.plan_length, A.DIM)
    A.validate(p.actions, A.FRANKA)
    assert np.array_equal(p.actions, again.actions)  # same seed, same plan
    P = cfg.planning.population
    assert p.proposals.shape == (P, cfg.plan_length, A.DIM) and p.scores.shape == (P,)
    # the last N proposals come from G: 3-4 mode-0 actions, then Cartesian deltas
    g = p.proposals[cfg.planning.gmm_proposals:]
    n0 = (g[:, :, 0] == 0).sum(1)
    assert set(n0.tolist()) <= {3, 4} and np.all(g[:, 0, 0] == 0) and np.all(g[:, -1, 0] == 1)
    # the plan scores at least as well as every initial proposal (CEM keeps elites)
    assert p.diagnostics["cem/score"] >= float(p.scores.max()) - 1e-4
    assert p.source in ("gmm", "affordance") and p.seconds > 0


def test_trials_open_and_closed_loop(setup, debug_detector):
    agent = _agent(setup)
    res = run_trials(agent, "cabinet", 2, seed=11, detector=debug_detector)
    s = res.summary()
    assert s["trials"] == 2 and s["seeds"] == [11, 12] and 0 <= s["success_rate"] <= 1 and len(res.plan_seconds) == 2
    assert s["precision"]["requested"] == "float32" and s["precision"]["resolved"] == "float32"  # debug pins float32
    assert all(e.actions.shape == (agent.config.plan_length, A.DIM) and e.policy == "swim" for e in res.episodes)
    # trials that join R_D (a continual round): the GMM fits them only with gmm_data=all; the rotation filter's rates
    # stay the collection's either way (the trials tried only the rotations the filter let through)
    rd = task_episodes([str(setup / "rd")], "cabinet") + res.episodes
    for data, extra in (("exploration", 0), ("all", 2)):
        with_trials = build_agent("swim", rd, agent.config.with_overrides({"gmm_data": data}), world_model=str(setup / "W"))
        assert len(with_trials.actions) == len(agent.actions) + extra and len(with_trials.grasps[0]) == len(agent.actions)
        assert all(np.array_equal(a, b) for a, b in zip(with_trials.grasps[0], agent.grasps[0]))
    closed = run_trials(_agent(setup, closed_loop="true"), "cabinet", 1, seed=11, closed_loop=True, detector=debug_detector)
    assert len(closed.plan_seconds) == agent.config.plan_length  # one plan per executed step
    assert closed.summary()["closed_loop"] and not s["closed_loop"]
    # labelled as the agent's trial, as the open-loop ones: a continual round leaves it out of the GMM's data
    assert closed.episodes[0].policy == "swim"
    assert closed.episodes[0].actions.shape == (agent.config.plan_length, A.DIM)
    # the closed-loop episode records what the open-loop one does (the task's outcome, the final privileged state)
    assert closed.episodes[0].info.keys() == res.episodes[0].info.keys() >= {"target_moved", "holding", "contact", "final",
                                                                             "image_size"}


def test_closed_loop_replans_every_k_steps(setup, debug_detector):
    from swim.agents.deploy import closed_loop_episode
    from swim.agents.perception import robot_for

    agent = _agent(setup, closed_loop="true", replan_every="3")
    L = agent.config.plan_length
    with robot_for("cabinet", 64, agent.config.region, debug_detector) as robot:
        ep, plans = closed_loop_episode(robot, agent, 11)
    # plans at steps 0, 3 and 6 of 8, each over the steps left; the trial executed each plan's first three actions
    assert [len(p.actions) for p in plans] == [L, L - 3, L - 6] and ep.actions.shape == (L, A.DIM)
    assert np.array_equal(ep.actions, np.concatenate([p.actions[:3] for p in plans]))
    from swim.config import ConfigError

    with pytest.raises(ConfigError, match="replan_every"):
        AgentConfig.preset("debug").with_overrides({"replan_every": str(L + 1)})


def test_closed_loop_regrasps_at_once_after_a_grasp_that_holds_nothing(setup, debug_detector):
    from swim.agents.deploy import closed_loop_episode
    from swim.agents.perception import robot_for

    agent = _agent(setup, closed_loop="true", replan_every="3", regrasp="true", regrasp_radius="0.02")
    L = agent.config.plan_length
    with robot_for("cabinet", 64, agent.config.region, debug_detector) as robot:
        ep, plans = closed_loop_episode(robot, agent, 12)
    starts = [L - len(p.actions) for p in plans]
    grasps = [t for t in range(L) if ep.actions[t, A.MODE_COLUMN] == 0 and "ok" not in ep.step_outcomes[:t]]
    failed = [t for t in grasps if ep.step_outcomes[t] != "ok"]
    assert failed, "the untrained agent's grasps are expected to miss in this world; pick another seed"
    m = agent.config.planning.gmm_proposals
    for t in failed:  # a grasp that held nothing: the next plan is made right after it, over whole proposals
        assert t + 1 in starts or t + 1 == L
        if t + 1 < L:  # G's proposals from their grasp: all 3-4 of their mode-0 actions (the tails from step t+1 lack one)
            g = plans[starts.index(t + 1)].proposals[m:]
            n = g.shape[1]  # the steps left: a late plan holds only the first of a proposal's mode-0 actions
            assert set((g[:, :, A.MODE_COLUMN] == 0).sum(1).tolist()) <= {min(3, n), min(4, n)}
            assert ep.actions[t + 1, A.MODE_COLUMN] == 0
            # none of its proposals grasps within 2 cm of the grasps that missed
            p = plans[starts.index(t + 1)].proposals[:, 0]
            gone = [ep.actions[k] for k in failed if k <= t]
            d = deproject(p[:, A.PIXEL], p[:, A.DEPTH_COLUMN], ep.intrinsics)[:, None] - deproject(
                np.stack(gone)[:, A.PIXEL], np.stack(gone)[:, A.DEPTH_COLUMN], ep.intrinsics)[None]
            assert np.linalg.norm(d, axis=-1).min() > 0.02
    # otherwise every 3 steps, executing each plan's first actions
    for a, b in zip(starts, starts[1:] + [L]):
        assert b - a == 3 or (b - a < 3 and (b - 1 in failed or b == L))
        assert np.array_equal(ep.actions[a:b], plans[starts.index(a)].actions[: b - a])


def test_regrasp_proposals_keep_away_from_missed_grasps():
    from swim.agents.swim_agent import away_from
    from swim.camera import Extrinsics, Intrinsics
    from swim.planning.proposals import View

    view = View(Intrinsics(fx=64.0, fy=64.0, cx=32.0, cy=32.0, width=64, height=64), Extrinsics(np.eye(4)))
    grasps = np.zeros((3, A.DIM), np.float32)
    grasps[:, A.PIXEL] = [[0.5, 0.5], [0.51, 0.5], [0.7, 0.5]]  # at 1 m: 0, 1 and 13 cm from the missed one
    grasps[:, A.DEPTH_COLUMN] = 1.0
    assert away_from(grasps, grasps[:1], view, 0.05).tolist() == [False, False, True]
    assert away_from(grasps, grasps[:1], view, 0.005).tolist() == [False, True, True]
    assert away_from(grasps[:2], grasps[:1], view, 0.05).all()  # none would be left: all kept


def test_a_grasp_is_needed_when_one_was_tried_and_nothing_is_held():
    from swim.agents.swim_agent import needs_grasp

    grasp, move = np.zeros(A.DIM, np.float32), np.eye(A.DIM, dtype=np.float32)[0]  # mode 0, mode 1
    obs = lambda held: {"proprioception": np.array([0, 0, 0, 0, 0, 0, float(held)])}  # noqa: E731
    assert needs_grasp(obs(False), [grasp, move]) and not needs_grasp(obs(True), [grasp, move])
    assert not needs_grasp(obs(False), []) and not needs_grasp(obs(False), [move, move])  # no grasp tried yet
    with pytest.raises(DeployError, match="proprioception"):
        needs_grasp({"rgb": None}, [grasp])


def test_auto_plan_equals_the_float32_plan_where_auto_picks_float32(setup, fake_cpu, observe_boxes):
    from swim.sim.env import SwimEnv

    fake_cpu(native=True, float32_s=1.0, bfloat16_s=2.0)  # the probe says bf16 is slower here
    auto, f32 = _agent(setup, **{"planning.precision": "auto"}), _agent(setup, **{"planning.precision": "float32"})
    assert auto.precision["requested"] == "auto" and auto.precision["resolved"] == "float32"
    env = SwimEnv("cabinet")
    try:
        obs = observe_boxes(env, env.reset(seed=7)[0])
        a, b = (agent.plan(obs, env.goal_image(), env.robot_spec, seed=7) for agent in (auto, f32))
    finally:
        env.close()
    assert np.array_equal(a.actions, b.actions) and np.array_equal(a.scores, b.scores)


def test_deploy_errors(setup, tmp_path):
    from swim.eval.run_config import RunConfig
    from swim.eval.run_state import RunContext
    from swim.features import FeatureError, make_backend

    (tmp_path / "empty").mkdir()
    with pytest.raises(DeployError, match="R_D is empty"):
        task_episodes([str(tmp_path / "empty")], "cabinet")
    with pytest.raises(DeployError, match="no such directory"):
        task_episodes([str(tmp_path / "missing")], "cabinet")
    with pytest.raises(DeployError, match="no episode of task 'drawer'"):
        task_episodes([str(setup / "rd")], "drawer")
    with pytest.raises(DeployError, match="R_D is empty"):
        build_agent("swim", [], AgentConfig.preset("debug"), world_model=str(setup / "W"))
    with pytest.raises(FeatureError, match="no such file.*R3M"):
        make_backend("r3m", tmp_path / "r3m.pt")
    cfg = RunConfig.preset("debug").with_overrides({"features": "r3m", "r3m_weights": str(tmp_path / "r3m.pt")})
    with pytest.raises(FeatureError, match="r3m.pt: no such file"):
        RunContext(cfg, tmp_path / "run")


def test_deploy_cli_end_to_end(setup, tmp_path, debug_detector_dir):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MUJOCO_GL": "egl"}
    base = [sys.executable, "-m", "swim", "deploy", "--task", "cabinet", "--world-model", str(setup / "W"),
            "--affordance", str(setup / "G"), "--episodes", str(setup / "rd"), "--trials", "2", "--preset", "debug",
            "--detector", str(debug_detector_dir)]
    out = subprocess.run(base + ["--json", "--out", str(tmp_path / "trials"), "--seed", "1", "--practice", "1"],
                         capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    s = json.loads(out.stdout)
    assert s["task"] == "cabinet" and s["trials"] == 2 and 0.0 <= s["success_rate"] <= 1.0 and s["plan_seconds_median"] > 0
    assert s["seeds"] == [101004, 101005]  # the worlds of `swim run --set seed=1`'s round-1 practice (2 trials a round)
    assert len(list((tmp_path / "trials").glob("episode_*.npz"))) == 2
    from PIL import Image

    Image.fromarray(np.zeros((48, 48, 3), np.uint8)).save(tmp_path / "goal.png")
    bad = subprocess.run(base + ["--goal", str(tmp_path / "goal.png")], capture_output=True, text=True, env=env, timeout=600)
    assert bad.returncode != 0 and "goal image of size 48x48" in bad.stderr and "Traceback" not in bad.stderr


def test_planning_compile_option_reaches_the_world_model(setup):
    """PlanningConfig.compile (on in the paper preset) makes the agent's W run compiled rollouts; debug stays eager."""
    assert not _agent(setup).view.model._compiled
    assert set(_agent(setup, **{"planning.compile": "true"}).view.model._compiled) == {"step", "reward"}


def test_summary_counts_success_by_plan_source():
    from types import SimpleNamespace

    from swim.agents.deploy import TrialResults

    eps = [SimpleNamespace(success=s, seed=i, info={"unstable": {"step": 0}} if i == 1 else {})
           for i, s in enumerate([True, False, True, True])]
    res = TrialResults("cabinet", "swim", episodes=eps, plan_seconds=[0.1] * 4, sources=["gmm", "affordance", "affordance", "gmm"])
    s = res.summary()
    assert s["plan_sources"] == {"affordance": 2, "gmm": 2} and s["unstable"] == 1
    assert s["success_by_source"] == {"affordance": {"trials": 2, "successes": 1}, "gmm": {"trials": 2, "successes": 2}}


def test_trials_through_the_robot_interface_equal_the_simulators_episodes(setup, debug_detector):
    """run_trials drives swim.hardware's SimRobot; its episodes are the agent's as a policy on the simulator, bit for bit."""
    from swim.agents.deploy import AgentPolicy
    from swim.hardware.episode import record_episode
    from swim.agents.perception import robot_for

    got = run_trials(_agent(setup), "cabinet", 2, seed=21, detector=debug_detector).episodes
    agent = _agent(setup)
    with robot_for("cabinet", 64, agent.config.region, debug_detector) as robot:
        want = [record_episode(robot, AgentPolicy(agent), 21 + i) for i in range(2)]
    for a, b in zip(got, want):
        assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth) and np.array_equal(a.actions, b.actions)
        assert (a.step_outcomes, a.success, a.info, a.seed) == (b.step_outcomes, b.success, b.info, b.seed)


def test_deploy_on_the_fake_robot_with_replayed_frames(setup, tmp_path, capsys):
    """`swim deploy --robot fake --camera replay`: a dry run draws proposals and plan and moves nothing; a trial
    records an episode marked as hardware (success unjudged without an operator)."""
    from PIL import Image

    from swim.cli.main import main
    from swim.data.episodes import EpisodeDataset

    assert main(["robot", "frames", "--task", "cabinet", "--seed", "5", "--out", str(tmp_path / "frames")]) == 0
    goal = tmp_path / "goal.png"
    Image.fromarray(np.zeros((96, 128, 3), np.uint8)).save(goal)  # a full-size photo: cropped and resized to 64x64
    base = ["deploy", "--task", "cabinet", "--world-model", str(setup / "W"), "--affordance", str(setup / "G"),
            "--episodes", str(setup / "rd"), "--preset", "debug", "--robot", "fake", "--camera", "replay",
            "--frames", str(tmp_path / "frames"), "--goal", str(goal), "--json"]
    capsys.readouterr()
    assert main(base + ["--dry-run"]) == 2 and "needs --detector DIR" in capsys.readouterr().err
    base += ["--set", "region.source=goal"]
    assert main(base + ["--dry-run", str(tmp_path / "plan.png")]) == 0
    s = json.loads(capsys.readouterr().out)
    assert Path(s["dry_run"]).stat().st_size > 1000 and len(s["preview_outcomes"]) == len(s["actions"])
    assert main(base + ["--trials", "1", "--out", str(tmp_path / "trials")]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["trials"] == 1 and s["robot"] == "fake" and s["success_rate"] == 0.0
    ep = EpisodeDataset(tmp_path / "trials")[0]
    assert ep.info["hardware"] == "fake" and ep.robot == "franka" and ep.task == "cabinet"
    assert main(["deploy", "--task", "cabinet", "--episodes", str(setup / "rd"), "--robot", "fake", "--camera", "replay",
                 "--frames", str(tmp_path / "frames")]) == 2
    assert "needs --goal IMAGE" in capsys.readouterr().err


class _StateRead(AttributeError):
    pass


class _Blind:
    """What a policy may read of the simulator (``robot_spec``, the world's seed, the goal image it is given);
    anything else raises."""

    def __init__(self, env):
        self._env = env

    @property
    def robot_spec(self):
        return self._env.robot_spec

    @property
    def seed(self):
        return self._env.world.seed

    def goal_image(self):
        return self._env.goal_image()

    def __getattr__(self, name):
        raise _StateRead(f"a policy read env.{name}: simulator state")


def test_acting_stages_read_no_simulator_truth(setup, tmp_path, monkeypatch, debug_detector):
    """Collection and deployment with the default region (the learned detector) give the same episodes when the
    segmentation pass is gone and the policy gets nothing of the simulator but the action spec and the goal image;
    the simulator-truth ablation cannot run so."""
    from swim.affordance import load
    from swim.agents.policy import AffordancePolicy
    from swim.agents.region import RegionConfig
    from swim.data.episodes import EpisodeDataset
    from swim.hardware.sim import SimRobot
    from swim.sim.rgbd import RGBDRenderer

    def act(out):
        collect_episodes("drawer", AffordancePolicy(load(setup / "G")), 2, out, seed=5, detector=debug_detector)
        trials = run_trials(_agent(setup, closed_loop="true", replan_every="3"), "cabinet", 1, seed=31, detector=debug_detector)
        return list(EpisodeDataset(out)) + trials.episodes

    seen = act(tmp_path / "seen")
    assert RegionConfig().source == "learned" and not RegionConfig().privileged

    def no_segmentation(*args, **kwargs):
        raise AssertionError("the segmentation pass was used")

    monkeypatch.setattr(RGBDRenderer, "segment", no_segmentation)
    monkeypatch.setattr(SimRobot, "policy_env", lambda self: _Blind(self.env))
    blind = act(tmp_path / "blind")
    for a, b in zip(seen, blind, strict=True):
        assert np.array_equal(a.actions, b.actions) and np.array_equal(a.rgb, b.rgb) and a.success == b.success
    with pytest.raises(AssertionError, match="segmentation pass"):  # the privileged ablation reads it
        collect_episodes("drawer", AffordancePolicy(load(setup / "G"), region="truth"), 1, tmp_path / "truth", seed=5)
