"""swim run --robot-episodes: every size runs, the sizes share what does not depend on them, the curve and W's
held-out prediction come out of the sizes' own results."""

import json
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from swim.cli.main import main  # noqa: E402
from swim.data.episodes import EpisodeDataset  # noqa: E402
from swim.errors import UserError  # noqa: E402
from swim.eval.curve import run_curve  # noqa: E402
from swim.eval.run_config import RunConfig  # noqa: E402
from swim.worldmodel.data import EpisodeSequences  # noqa: E402
from swim.worldmodel.evaluate import heldout_metrics  # noqa: E402
from swim.worldmodel.train import load  # noqa: E402

AGENTS = "swim,mbrl_affordance,bc_affordance"


@pytest.fixture(scope="module")
def curve(tmp_path_factory):
    out = tmp_path_factory.mktemp("curve")
    cfg = RunConfig.preset("debug").with_overrides({"tasks": "cabinet", "agents": AGENTS, "continual_rounds": "0"})
    lines: list[str] = []
    run_curve(cfg, [2, 3], [0], out, log=lines.append)
    return out, lines


def test_the_sizes_share_what_does_not_depend_on_them(curve):
    out, lines = curve
    first, second = out / "episodes-2/seed-0/stages", out / "episodes-3/seed-0/stages"
    for name in ("humanvideo", "clips", "affordance", "pretrain", "detector"):
        assert (second / name).is_symlink() and (second / name).resolve() == (first / name).resolve()
        assert sum(line == f"[stage] {name}: running" for line in lines) == 1
    a, b = sorted((first / "collect-cabinet").glob("episode_*.npz")), sorted((second / "collect-cabinet").glob("episode_*.npz"))
    assert len(a) == 2 and len(b) == 3
    assert [p.stat().st_ino for p in a] == [p.stat().st_ino for p in b[:2]]  # the first two linked, the third collected
    data = EpisodeDataset(second / "collect-cabinet")
    assert [data.meta(i)["seed"] for i in range(3)] == [data.meta(0)["seed"] + i for i in range(3)]
    for stage in ("finetune-franka", "mbrl-franka", "deploy-swim-cabinet"):  # every size trains and deploys its own
        assert not (second / stage).is_symlink() and (second / stage / "stage.json").exists()


def test_the_curve_is_each_sizes_own_results(curve):
    out, _ = curve
    r = json.loads((out / "report/results.json").read_text())
    assert r["sizes"] == [2, 3] and set(r["curve"]) == set(AGENTS.split(","))
    for j, n in enumerate(r["sizes"]):
        own = json.loads((out / f"episodes-{n}/report/results.json").read_text())
        for agent, c in r["curve"].items():
            task = own["tasks"]["cabinet"] if agent == "swim" else own["baselines"][agent]["cabinet"]
            assert c["tasks"]["cabinet"][j]["successes"] == task["successes"] and c["mean"][j]["trials"] == 2
            assert c["mean"][j]["ci95"][0] <= c["mean"][j]["success_rate"] <= c["mean"][j]["ci95"][1]
    assert set(r["ratios"]) == {"swim/mbrl_affordance"} and len(r["ratios"]["swim/mbrl_affordance"]) == 2
    for name in ("curve.png", "world_model.png", "index.html", "curve.md"):
        assert (out / "report" / name).stat().st_size > 0
    assert "| SWIM |" in (out / "report/curve.md").read_text()


def test_w_is_measured_on_episodes_no_w_trained_on(curve):
    out, _ = curve
    wm = json.loads((out / "report/results.json").read_text())["world_model"]
    assert wm["sizes"] == [0, 2, 3] and set(wm["agents"]) == {"swim", "mbrl_affordance"}
    held = out / "episodes-3/seed-0/stages/deploy-bc_affordance-cabinet/episodes"
    pre = load(out / "episodes-2/seed-0/stages/pretrain")[0]
    direct = heldout_metrics(pre, EpisodeSequences([str(held)], pre.cfg.image_size, 6))
    swim, scratch = wm["agents"]["swim"]["franka"], wm["agents"]["mbrl_affordance"]["franka"]
    assert swim[0]["open_loop_mse"] == pytest.approx(direct["open_loop_mse"], rel=1e-5)  # N = 0: the pre-trained W
    assert scratch[0]["open_loop_mse"] != pytest.approx(swim[0]["open_loop_mse"], rel=1e-3)  # a fresh W
    assert swim[1]["recon_mse"] != pytest.approx(swim[0]["recon_mse"], rel=1e-4)  # fine-tuning changed W
    assert json.loads((out / "stages/heldout-seed0-swim-franka-3/stage.json").read_text())["key"]["heldout"] == \
        {"cabinet": "../episodes-3/seed-0/stages/deploy-bc_affordance-cabinet/episodes"}


def test_heldout_metrics_do_not_depend_on_padding(curve):
    """Episodes of different lengths are padded in a batch; the masked metrics must not see the padding."""
    out, _ = curve
    held = out / "episodes-3/seed-0/stages/deploy-bc_affordance-cabinet/episodes"
    model = load(out / "episodes-3/seed-0/stages/finetune-franka")[0]
    source = EpisodeSequences([str(held)], model.cfg.image_size, 6)
    one, all_ = heldout_metrics(model, source, batch_size=1), heldout_metrics(model, source, batch_size=16)
    assert {k: pytest.approx(v, rel=1e-4) for k, v in one.items()} == all_


def test_a_rerun_redoes_nothing(curve):
    out, _ = curve
    before = (out / "report/results.json").read_text()
    lines: list[str] = []
    cfg = RunConfig.preset("debug").with_overrides({"tasks": "cabinet", "agents": AGENTS, "continual_rounds": "0"})
    run_curve(cfg, [2, 3], [0], out, log=lines.append)
    assert not [line for line in lines if line.endswith(": running")]
    assert json.loads((out / "report/results.json").read_text())["curve"] == json.loads(before)["curve"]


@pytest.mark.parametrize("sizes", [[3, 2], [2, 2], [0, 2], []])
def test_sizes_must_increase(tmp_path, sizes):
    with pytest.raises(UserError, match="increasing order"):
        run_curve(RunConfig.preset("debug"), sizes, [0], tmp_path / "c")
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("argv, message", [
    (["--robot-episodes", "5,x"], "give integers"),
    (["--robot-episodes", "5,10", "--set", "episodes_per_task=3"], "with --robot-episodes only"),
])
def test_cli_checks_the_sizes(tmp_path, capsys, argv, message):
    assert main(["run", "--preset", "debug", "--out", str(tmp_path / "c"), *argv]) != 0
    assert message in capsys.readouterr().err
