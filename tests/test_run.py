"""swim run: presets, the stage cache resuming after a failure inside a stage, and (slow) the debug run end to end."""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")

from swim.agents.kinds import KINDS  # noqa: E402
from swim.eval import stage_names as names  # noqa: E402
from swim.eval.benchmark import round_agents, round_data  # noqa: E402
from swim.eval.run_config import RunConfig, robots_of  # noqa: E402
from swim.eval.run_stages import collect, train_affordance, train_detector  # noqa: E402
from swim.eval.run_state import Done, Round, RunContext, RunState  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_presets():
    paper = RunConfig.preset("paper")
    assert paper.agent.planning.gmm_proposals == 1400 and paper.agent.planning.affordance_proposals == 600
    assert paper.agent.planning.iterations == 3 and paper.trials == 25 and paper.continual_iterations == 50
    assert paper.finetune.iterations == 200 and paper.finetune.batch_size == 24 and paper.pretrain.train.iterations == 6000
    assert paper.joint_iterations() == 300  # the paper's joint W: 300 against a single-task W's 200
    assert paper.pretrain.model.deter == 600 and paper.pretrain.model.stoch == 50
    assert set(paper.agents) == {"swim", "mbrl_affordance", "bc_affordance"} and len(paper.tasks) == 6
    quick = RunConfig.preset("quick")
    assert quick.trials == 25 and len(quick.tasks) == 6 and quick.extraction.compensate_camera is False  # nested preset applied
    assert quick.finetune_job().model == quick.pretrain.model  # fine-tuning keeps the pre-trained architecture
    medium = RunConfig.preset("medium")  # quick's parts, W trained longer on more data, quick's G
    assert medium.pretrain.model == quick.pretrain.model and medium.humanvideo == quick.humanvideo
    assert medium.affordance == quick.affordance and medium.episodes_per_task > quick.episodes_per_task
    assert medium.pretrain.train.iterations > quick.pretrain.train.iterations and medium.finetune.iterations > quick.finetune.iterations
    assert "medium" in RunConfig.preset_names()
    assert medium.joint_iterations() == 3 * medium.finetune.iterations and quick.joint_iterations() == quick.finetune.iterations
    saved = medium.to_dict()
    assert RunConfig.from_dict(saved).joint_iterations() == 3 * medium.finetune.iterations
    del saved["joint_finetune_scale"]  # a config saved before the field existed trained a joint W as long as a single one
    assert RunConfig.from_dict(saved).joint_iterations() == medium.finetune.iterations
    assert medium.agent.gmm_data == "exploration"
    del saved["agent"]["gmm_data"]  # ... and fitted the GMM to all of R_D, trials included
    assert RunConfig.from_dict(saved).agent.gmm_data == "all"
    assert robots_of(paper.tasks) == {"franka": ["cabinet", "veggies", "knife"], "stretch": ["drawer", "dishwasher", "can"]}
    with pytest.raises(ValueError, match="tasks"):
        RunConfig.preset("debug").with_overrides({"tasks": "cabinet,nope"})
    with pytest.raises(ValueError, match="r3m_weights"):
        RunConfig.preset("debug").with_overrides({"features": "r3m"})


def test_collection_and_deployment_worlds_are_disjoint():
    from swim.agents.deploy import trial_seed
    from swim.eval.run_config import collection_seed

    for seed in (0, 1, 7):
        cfg = RunConfig.preset("quick").with_overrides({"seed": str(seed), "continual_rounds": "2"})
        worlds = {t: set(range(collection_seed(t, seed), collection_seed(t, seed) + cfg.episodes_per_task)) for t in cfg.tasks}
        # every round evaluates in the same worlds; each round's practice (the next round's data) in worlds of its own
        blocks = [trial_seed(seed, None, cfg.trials)] + [trial_seed(seed, k, cfg.trials) for k in range(2)]
        assert blocks == [trial_seed(seed)] + [trial_seed(seed) + (k + 1) * cfg.trials for k in range(2)]
        with pytest.raises(ValueError, match="trials"):
            trial_seed(seed, 0)  # a practice block without the round's size would be the evaluation's worlds
        rounds = [set(range(b, b + cfg.trials)) for b in blocks]
        assert all(not rounds[a] & rounds[b] for a in range(3) for b in range(a))
        trials = set().union(*rounds)
        for t, w in worlds.items():
            assert not w & trials  # no trial replays a collection world
            assert all(not w & v for u, v in worlds.items() if u != t)  # the kitchen's tasks collect in different worlds
    with pytest.raises(ValueError, match="episodes_per_task"):
        RunConfig.preset("debug").with_overrides({"episodes_per_task": "1001"})


def test_stage_names_are_those_of_existing_run_folders():
    """Run folders resume from cache only while the stages keep their names."""
    assert names.collection("can", "affordance") == "collect-can" and names.collection("can", "pix") == "collect-pix-can"
    assert names.labels(Path("round1-deploy-swim-can") / "episodes") == "rewards-round1-deploy-swim-can-episodes"
    assert [names.model(KINDS[a], "stretch") for a in ("swim", "mbrl_affordance")] == ["finetune-stretch", "mbrl-stretch"]
    assert names.model(KINDS["mbrl_pix_single"], "can") == "mbrl-pix-can"
    assert names.model(KINDS["swim"], "franka", 2) == "round2-finetune-franka"
    assert names.deploy("bc_pix", "can") == "deploy-bc_pix-can" and names.deploy("swim", "can", 1) == "round1-deploy-swim-can"
    assert names.practice("swim", "can") == "practice-swim-can" and names.practice("swim", "can", 1) == "round1-practice-swim-can"


def test_each_round_plans_on_the_collection_and_every_earlier_round_of_swim_practice():
    stages = Path("stages")
    state = RunState(stages / "humanvideo", stages / "clips", stages / "affordance", stages / "pretrain", stages / "detector",
                     collections={a: {"can": Done(stages / names.collection("can", a), {})} for a in ("affordance", "pix")})
    for k in range(2):  # rounds 0 and 1 ran: SWIM's and a baseline's evaluation trials, SWIM's practice
        state.rounds.append(Round(k, round_data(state, k), trials={
            a: {"can": Done(stages / names.deploy(a, "can", k), {})} for a in ("swim", "bc_affordance")},
            practice={"can": Done(stages / names.practice("swim", "can", k), {})}))
    rd = round_data(state, 2)  # the evaluation trials never join R_D: their worlds are every round's test
    assert rd["affordance"]["can"] == [stages / "collect-can", stages / "practice-swim-can" / "episodes",
                                       stages / "round1-practice-swim-can" / "episodes"]
    assert rd["pix"]["can"] == [stages / "collect-pix-can"] and state.rounds[0].rd["affordance"]["can"] == [stages / "collect-can"]
    cfg = RunConfig.preset("debug").with_overrides({"agents": "swim,bc_affordance,mbrl_pix_single"})
    assert [a.name for a in round_agents(cfg, 0)] == ["swim", "bc_affordance", "mbrl_pix_single"]
    assert [a.name for a in round_agents(cfg, 1)] == ["swim"]


def test_stage_cache_resumes_after_failure(tmp_path):
    from swim.affordance import AffordanceModel
    from swim.data.episodes import EpisodeDataset
    from swim.training import checkpoint

    cfg = RunConfig.preset("debug").with_overrides({"tasks": "drawer", "episodes_per_task": "2"})

    def untrained_g(folder):
        torch.manual_seed(0)
        checkpoint.save(folder, config=cfg.affordance, model=AffordanceModel(cfg.affordance.model))
        return {"untrained": True}

    logs = []
    ctx = RunContext(cfg, tmp_path, log=logs.append, fail_at="collect-drawer")
    g = ctx.stage(names.AFFORDANCE, {"cfg": cfg.affordance.to_dict()}, untrained_g).path  # the key train_affordance uses
    det = train_detector(ctx).path
    with pytest.raises(RuntimeError, match="injected failure in stage collect-drawer"):
        collect(ctx, g, det)
    assert len(EpisodeDataset(tmp_path / "stages" / "collect-drawer")) == 2  # the work done is on disk
    assert ctx.cache.done("collect-drawer") is None  # ... but the stage is not marked finished

    written = {p: p.stat().st_mtime_ns for p in (tmp_path / "stages" / "collect-drawer").glob("episode_*.npz")}
    logs.clear()
    again = RunContext(cfg, tmp_path, log=logs.append)
    assert train_affordance(again, tmp_path / "stages" / names.CLIPS).path == g  # finished: not rerun (it would train G)
    assert any("affordance: cached" in m for m in logs)
    summary = collect(again, g, det)["drawer"].summary
    assert summary["episodes"] == 2 and "new" not in summary  # the stage's result, not one invocation's count
    assert {p: p.stat().st_mtime_ns for p in written} == written  # resumed: nothing recollected
    assert again.cache.done("collect-drawer") is not None
    bigger = RunContext(cfg.with_overrides({"episodes_per_task": "3"}), tmp_path, log=logs.append)
    with pytest.raises(Exception, match="other settings"):
        collect(bigger, g, det)


@pytest.mark.slow
def test_swim_run_debug_end_to_end(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MUJOCO_GL": "egl"}
    cmd = [sys.executable, "-m", "swim", "run", "--preset", "debug", "--out", str(tmp_path / "run")]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
    assert out.returncode == 0, out.stderr[-3000:]
    report = tmp_path / "run" / "report"
    res = json.loads((report / "results.json").read_text())
    assert set(res["tasks"]) == {"cabinet", "drawer"} and len(res["continual"]) == 2
    # round 1 is evaluated in round 0's worlds; it learnt from practice trials in worlds of their own
    stages = tmp_path / "run" / "stages"
    seeds = {name: json.loads((stages / name / "stage.json").read_text())["summary"]["seeds"]
             for name in ("deploy-swim-cabinet", "round1-deploy-swim-cabinet", "practice-swim-cabinet")}
    assert seeds["round1-deploy-swim-cabinet"] == seeds["deploy-swim-cabinet"] == [100000, 100001]
    assert seeds["practice-swim-cabinet"] == [100002, 100003]
    assert "practice" in res["continual"][0] and "practice" not in res["continual"][1]
    assert set(res["continual"][1]["paired"]) == {"cabinet", "drawer"} and "paired" not in res["continual"][0]
    assert not (stages / "round1-practice-swim-cabinet").exists()  # the last round has no next round to practise for
    # what each part's precision resolved to, from the stages that ran it (the debug preset pins float32)
    assert set(res["precision"]) == {"affordance_training", "worldmodel_pretraining", "worldmodel_finetuning", "planning",
                                     "bc_features"}
    assert all(p["resolved"] == "float32" for p in res["precision"].values())
    assert res["precision"]["affordance_training"]["requested"] == "float32"
    # G's crop comes from the learned detector, which sees pixels only: named, in the summary too, with its quality
    assert res["stand_ins"]["region"]["source"] == "learned" and res["stand_ins"]["region"]["privileged"] is False
    assert res["stand_ins"]["region"]["part"] == "goal"  # debug centres it on the part the goal shows moved
    assert "from the camera's pixels" in res["summary"] and "where the goal image differs most" in res["summary"]
    assert 0.0 <= res["detector"]["hit_rate"] <= 1.0 and res["detector"]["objects"] > 0
    assert set(res["detector"]["per_task"]) == {"cabinet", "drawer"}
    assert "The detector: held-out hit rate" in res["summary"]
    assert '<table id="detector">' in (report / "index.html").read_text()
    assert res["settings"]["versions"]["torch"] == torch.__version__ and res["settings"]["versions"]["mujoco"]
    # the CPU and threads every figure of the run depends on
    assert res["machine"]["torch_threads"] >= 1 and res["machine"]["cpu"] and set(res["machine"]["flags"]) >= {"avx2", "amx_bf16"}
    for name in ("index.html", "success_per_task.png", "continual.png", "rollouts_franka.png", "proposals_cabinet.png"):
        assert (report / name).is_file(), name
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser:  # every picture of the page decodes in a real browser
        dom = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                              f"--user-data-dir={tempfile.mkdtemp()}", "--virtual-time-budget=5000", "--dump-dom",
                              (report / "index.html").as_uri()], capture_output=True, text=True, timeout=120).stdout
        n = len(list(report.glob("*.png")))
        assert f'data-images-loaded="{n}/{n}"' in dom
    # the terminal shows the success per task and the report's path once
    rate = res["tasks"]["cabinet"]["success_rate"]
    assert any(line.startswith("cabinet") and f"{rate:.2f}" in line for line in out.stdout.splitlines()), out.stdout[-2000:]
    assert out.stdout.count("report: ") == 1 and out.stdout.rstrip().endswith(str(report / "index.html"))
    assert f"agent: {tmp_path / 'run' / 'agent'}" in out.stdout and (tmp_path / "run" / "agent" / "manifest.json").is_file()
    rerun = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert rerun.returncode == 0 and "running" not in rerun.stdout  # every stage cached
