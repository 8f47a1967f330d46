"""The paper's Table 1: the pix agents' action space, the single-task agents' data, the table writer, a debug run."""

import json
import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from swim import actions as A  # noqa: E402
from swim.agents.kinds import AGENTS, KINDS  # noqa: E402
from swim.agents.region import RegionConfig, task_region  # noqa: E402
from swim.agents.sources import CropSource  # noqa: E402
from swim.agents.swim_agent import affordance_proposals  # noqa: E402
from swim.eval import table1  # noqa: E402
from swim.eval import benchmark, stage_names as names  # noqa: E402
from swim.eval.run_config import RunConfig  # noqa: E402
from swim.stats import success_summary  # noqa: E402


def _in_box(acts, box, pixel):
    """Every mode-0 pixel inside ``box`` as the sampler snaps it outwards to whole pixels (of size ``pixel``)."""
    mode0 = acts[..., 0] == A.MODE_AFFORDANCE
    u, v = acts[..., 3][mode0], acts[..., 4][mode0]
    lo, hi = np.floor(np.array(box[:2]) / pixel) * pixel, np.ceil(np.array(box[2:]) / pixel) * pixel
    return mode0.any() and np.all((u >= lo[0]) & (u <= hi[0]) & (v >= lo[1]) & (v <= hi[1]))


def _cabinet_proposals(source, n):
    """``n`` proposals of length 10 from ``source`` on cabinet world 3, in the stand-in's box: (seqs, box, obs, spec)."""
    from swim.hardware.sim import SimRobot

    with SimRobot("cabinet", truth_boxes=True) as robot:
        obs = robot.reset(3)
        box = task_region(obs, None, RegionConfig(source="truth"))
        seqs = affordance_proposals(source, obs, robot.robot_spec, n, 10, seed=3, box=box).numpy()
    return seqs, box, obs, robot.robot_spec


def test_pix_proposals_lie_in_the_crop_and_cover_it():
    seqs, box, obs, spec = _cabinet_proposals(CropSource(), 400)
    assert seqs.shape == (400, 10, 9)
    assert _in_box(seqs, box, 1 / obs["rgb"].shape[0])
    A.validate(seqs.reshape(-1, 9), spec)
    # uniform in the crop, not clustered: the grasps spread over most of the box in both directions
    grasp = seqs[:, 0, 3:5]
    assert np.ptp(grasp[:, 0]) > 0.8 * (box[2] - box[0]) and np.ptp(grasp[:, 1]) > 0.8 * (box[3] - box[1])


def test_table_writer_handles_missing_agents_and_zero_successes(tmp_path):
    def entry(k, n=25):
        return {"robot": "franka", **success_summary([i < k for i in range(n)])}

    tasks = {t: entry(10) for t in table1.TASKS}
    results = {"tasks": tasks, "baselines": {"bc_pix": {t: entry(0) for t in table1.TASKS},
                                              "mbrl_pix_single": {"cabinet": entry(3)}}}
    md = table1.markdown(results)
    measured = md.split("The paper")[0]
    lines = {line.split(" | ")[0].strip("| "): line for line in measured.splitlines() if line.startswith("| ")}
    assert "0.40 (0.23-0.59)" in lines["SWIM"] and lines["SWIM"].endswith("**0.40** |")
    assert lines["BC-Pix"].count("0.00 (0.00-0.13)") == 6 and "**0.00**" in lines["BC-Pix"]
    assert "incomplete" in lines["MBRL-Pix-single"]  # one task measured: no mean
    assert lines["SWIM-single"].endswith("| - | - |") and lines["MBRL-single"].endswith("| - | - |")
    assert "0.79" in md  # the paper's SWIM mean beside the measured
    verdicts = {f["claim"]: f["verdict"] for f in table1.findings(results)}
    assert verdicts[table1.FINDINGS[3][0]] == "not run"  # no BC-Affordance
    results["baselines"]["bc_affordance"] = {t: entry(4) for t in table1.TASKS}  # 0.16 against SWIM's 0.40
    verdicts = {f["claim"]: f["verdict"] for f in table1.findings(results)}
    assert verdicts[table1.FINDINGS[5][0]] == "reproduced" and verdicts[table1.FINDINGS[3][0]] == "reproduced"
    results["baselines"]["bc_affordance"] = {t: entry(8) for t in table1.TASKS}  # 0.32: not 2x below SWIM
    assert {f["claim"]: f["verdict"] for f in table1.findings(results)}[table1.FINDINGS[5][0]] == "not reproduced"
    # the Cartesian finding needs 5x: 0.40 against 0.12 is apart but only 3.3x, against 0.04 it is 10x
    results["baselines"]["mbrl_affordance_single"] = {t: entry(40, 100) for t in table1.TASKS}
    for k, verdict in ((12, "not reproduced"), (4, "reproduced")):
        results["baselines"]["mbrl_single"] = {t: entry(k, 100) for t in table1.TASKS}
        assert {f["claim"]: f["verdict"] for f in table1.findings(results)}[table1.FINDINGS[4][0]] == verdict
    for name in ("mbrl_affordance_single", "mbrl_single"):
        del results["baselines"][name]
    del results["baselines"]["bc_affordance"]
    page = table1.html_table(results)
    assert "BC-Pix" in page and "SWIM-single" not in page
    assert table1.plot_joint_vs_single(results, tmp_path / "f.png") is None  # no single/joint pair ran
    results["baselines"]["swim_single"] = {t: entry(5) for t in table1.TASKS}
    assert table1.plot_joint_vs_single(results, tmp_path / "f.png").stat().st_size > 1000


@pytest.fixture(scope="module")
def table1_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("table1")
    cfg = RunConfig.preset("debug").with_overrides({"tasks": "cabinet,knife,drawer", "agents": ",".join(AGENTS),
                                                     "continual_rounds": "0"})
    benchmark.run(cfg, out, log=lambda s: None)
    return out


def _key(run, stage):
    return json.loads((run / "stages" / stage / "stage.json").read_text())["key"]


def test_every_agent_trains_on_its_own_data(table1_run):
    run = table1_run
    # one W per task for the -single agents, on that task's episodes only; MBRL ones without the pre-training
    assert _key(run, "finetune-knife")["roots"] == ["collect-knife"] and _key(run, "finetune-knife")["init"] == "pretrain"
    assert _key(run, "mbrl-knife")["roots"] == ["collect-knife"] and _key(run, "mbrl-knife")["init"] == "None"
    assert _key(run, "mbrl-pix-knife")["roots"] == ["collect-pix-knife"] and _key(run, "mbrl-pix-knife")["init"] == "None"
    # the joint models see every task of their robot
    assert _key(run, "finetune-franka")["roots"] == ["collect-cabinet", "collect-knife"]
    assert _key(run, "mbrl-franka")["roots"] == ["collect-cabinet", "collect-knife"] and _key(run, "mbrl-franka")["init"] == "None"
    for task in ("cabinet", "knife", "drawer"):
        for kind in KINDS.values():
            key = _key(run, names.deploy(kind.name, task))
            assert key["rd"] == [names.collection(task, kind.actions)]
            if not kind.uses_world_model:
                assert key["model"] == "None"
                continue
            w = task if kind.world_model == "single" else "stretch" if task == "drawer" else "franka"
            if kind.world_model == "single" or w == "franka":
                assert key["model"] == names.model(kind, w)
                continue
            # the Stretch's joint W plans each task with its reward head refitted to that task's episodes alone
            assert key["model"] == names.head(kind, w, task)
            head = _key(run, key["model"])
            assert head["model"] == names.model(kind, w) and head["roots"] == [names.collection(task, kind.actions)]


def test_pix_collection_draws_pixels_in_the_crop_not_from_g(table1_run):
    from swim.data.episodes import EpisodeDataset

    g_eps, pix_eps = (list(EpisodeDataset(table1_run / "stages" / f"collect-{p}cabinet")) for p in ("", "pix-"))
    assert [e.policy for e in pix_eps] == ["pix"] * len(pix_eps)
    assert [e.seed for e in pix_eps] == [e.seed for e in g_eps]  # the same worlds, another action space
    for e in pix_eps:
        n0 = int((e.actions[:, 0] == A.MODE_AFFORDANCE).sum())
        assert 3 <= n0 <= 4 and np.all(e.actions[:n0, 0] == A.MODE_AFFORDANCE)
    assert not np.allclose(g_eps[0].actions[:3], pix_eps[0].actions[:3])


def test_cartesian_collection_starts_near_the_crop_centre_and_acts_only_cartesian(table1_run):
    """MBRL-single's episodes: Cartesian actions only (the paper's m_t = 1), as long as G's; the gripper closes with a
    Cartesian action's grip command; planning proposes the same shape."""
    from swim.agents.sources import CartesianSource
    from swim.data.episodes import EpisodeDataset

    g_eps, eps = (list(EpisodeDataset(table1_run / "stages" / f"collect-{p}cabinet")) for p in ("", "cartesian-"))
    assert [e.policy for e in eps] == ["cartesian"] * len(eps) and [e.seed for e in eps] == [e.seed for e in g_eps]
    for e in eps:
        assert np.all(e.actions[:, 0] == A.MODE_CARTESIAN) and e.actions[0, A.GRIP_COLUMN] == A.GRIP_KEEP
        assert 9 <= len(e.actions) <= 14  # as long as G's episodes: 3-4 + 6-10 actions
    seqs, box, obs, _ = _cabinet_proposals(CartesianSource(), 50)
    assert seqs.shape == (50, 10, 9) and np.all(seqs[..., 0] == A.MODE_CARTESIAN)
    assert np.all(seqs[:, :1] == seqs[:1, :1])  # one start for every proposal
    grips = seqs[:, 1:4, A.GRIP_COLUMN]  # the source's actions after the start grasp now and then, the tail never
    assert set(np.unique(grips)) == {A.GRIP_KEEP, A.GRIP_CLOSE} and np.all(seqs[:, 4:, A.GRIP_COLUMN] == A.GRIP_KEEP)
    assert seqs[:, 2:, 6:9].std() > 0.02  # the deltas vary on every axis


def test_cartesian_start_brings_the_gripper_in_front_of_the_crop_centre():
    """The start moves, computed from pixels, depth, calibration and the gripper's position, end ``standoff`` in
    front of the surface at the crop's centre: the paper's MBRL starts near the detected object."""
    from swim.affordance.sample import crop_centre
    from swim.agents.sources import CartesianSource, cartesian_start
    from swim.camera import Extrinsics, Intrinsics, deproject
    from swim.hardware.sim import SimRobot

    source = CartesianSource()
    with SimRobot("cabinet", truth_boxes=True) as robot:
        obs = robot.reset(3)
        box = task_region(obs, None, RegionConfig(source="truth"))
        start = cartesian_start(source, obs, robot.robot_spec, box)
        for a in start:
            assert robot.execute(a).outcome == "ok"
        reached = robot.observe()["proprioception"][:3]
    pixel, depth = crop_centre(obs["rgb"], obs["depth"], box)
    want = deproject(pixel, np.float64(depth - source.standoff), Intrinsics.from_array(obs["intrinsics"]),
                     Extrinsics(np.asarray(obs["extrinsics"])))
    assert 1 <= len(start) <= 2 and np.linalg.norm(reached - want) < 0.02
    with pytest.raises(Exception, match="proprioception"):
        cartesian_start(source, {k: v for k, v in obs.items() if k != "proprioception"}, robot.robot_spec, box)


def test_table1_report(table1_run):
    report = table1_run / "report"
    md = (report / "table1.md").read_text()
    res = json.loads((report / "results.json").read_text())
    assert set(res["baselines"]) == set(AGENTS) - {"swim"}
    assert set(res["collection_pix"]) == set(res["collection_cartesian"]) == {"cabinet", "knife", "drawer"}
    for kind in KINDS.values():
        assert kind.paper in md
    assert (report / "joint_vs_single.png").is_file() and 'id="table1"' in (report / "index.html").read_text()
