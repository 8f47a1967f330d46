"""Task reward heads (swim.worldmodel.head): W's head refitted to one task's labels, every other weight kept."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from swim.cli.main import main
from swim.synthetic.squares import write_clips, write_episodes
from swim.training.contract import TrainingError
from swim.worldmodel import losses as L
from swim.worldmodel.config import WorldModelJobConfig
from swim.worldmodel.data import ClipSequences, EpisodeSequences
from swim.worldmodel.head import HEAD_CONFIG, HeadConfig, head_inputs, train
from swim.worldmodel.train import load, train as train_w

os.environ["SWIM_PROGRESS"] = "0"
pytestmark = pytest.mark.usefixtures("one_torch_thread")
CONFIG = HeadConfig(steps=300, batch_size=64)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("head")
    clips = write_clips(root / "clips", 8, size=16)
    episodes = write_episodes(root / "episodes", 6, size=16, steps=(2, 4))
    job = WorldModelJobConfig.preset("debug")
    train_w(job, ClipSequences(str(clips), 16), root / "w")
    return {"w": root / "w", "episodes": episodes, "root": root}


def progress(i: int, ep):  # type: ignore[no-untyped-def]
    """A label W's features carry: the frame's mean brightness (frames change with the actions), and the last frame
    as the goal."""
    r = ep.rgb.reshape(ep.rgb.shape[0], -1).mean(-1).astype(np.float32) / 255.0
    return r, np.ones(r.shape, bool), ep.rgb[-1]


def labelled(trained: dict[str, Path], fn=progress) -> EpisodeSequences:  # type: ignore[no-untyped-def]
    return EpisodeSequences([str(trained["episodes"])], 16, seq_len=3, reward_fn=fn)


def test_the_head_fits_the_labels_and_every_other_weight_is_ws(trained: dict[str, Path], tmp_path: Path) -> None:
    source = labelled(trained)
    result = train(CONFIG, trained["w"], source, tmp_path / "h")
    before, _ = load(trained["w"])
    after, job = load(tmp_path / "h")  # a whole W, in W's format
    assert job == load(trained["w"])[1]
    changed = [k for k, v in before.state_dict().items() if not torch.equal(v, after.state_dict()[k])]
    assert changed and all(k.startswith("reward_head.") for k in changed)
    # fitted: far below a constant guess (the labels' mean) on the task's own frames, and below W's own head
    x, y = head_inputs(after, source)
    assert len(y) == 6 * 7  # whole episodes (T + 1 frames each), though seq_len is 3
    with torch.no_grad():
        fitted = float(L.reward_nll(after.reward_head(x).squeeze(-1), y).mean())
    constant = float(L.reward_nll(y.mean().expand_as(y), y).mean())
    assert fitted < 0.5 * constant
    assert result.metrics["train/head_nll"] == pytest.approx(fitted, rel=1e-5)
    assert result.metrics["train/head_nll_before"] > fitted
    assert HeadConfig.load(tmp_path / "h" / HEAD_CONFIG) == CONFIG


def test_same_seed_same_head_another_seed_another(trained: dict[str, Path], tmp_path: Path) -> None:
    heads = []
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        train(HeadConfig(steps=20, batch_size=16, seed=seed), trained["w"], labelled(trained), tmp_path / name)
        heads.append(load(tmp_path / name)[0].reward_head.state_dict())
    assert all(torch.equal(heads[0][k], heads[1][k]) for k in heads[0])
    assert not all(torch.equal(heads[0][k], heads[2][k]) for k in heads[0])


def test_episodes_without_labels_are_refused_before_anything_is_written(trained: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(TrainingError, match="reward labels"):
        train(CONFIG, trained["w"], EpisodeSequences([str(trained["episodes"])], 16, seq_len=3), tmp_path / "none")
    nothing = lambda i, ep: (np.zeros(ep.rgb.shape[0], np.float32), np.zeros(ep.rgb.shape[0], bool), ep.rgb[-1])  # noqa: E731
    with pytest.raises(TrainingError, match="no labelled frame"):
        train(CONFIG, trained["w"], labelled(trained, nothing), tmp_path / "masked")
    no_goal = lambda i, ep: progress(i, ep)[:2] + (None,)  # noqa: E731
    with pytest.raises(TrainingError, match="goal-conditioned"):
        train(CONFIG, trained["w"], labelled(trained, no_goal), tmp_path / "nogoal")
    assert not (tmp_path / "none" / "checkpoint").exists() and not (tmp_path / "masked" / "checkpoint").exists()
    with pytest.raises(Exception, match="steps"):
        HeadConfig(steps=0)


def test_cli_refuses_episodes_of_no_simulated_task(trained: dict[str, Path], tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    # the CLI labels the episodes against their task's goal image; synthetic squares have none
    out = tmp_path / "cli"
    assert main(["worldmodel", "head", "--model", str(trained["w"]), "--episodes", str(trained["episodes"]),
                 "--out", str(out), "--preset", "debug"]) == 2
    assert "no simulated task" in capsys.readouterr().err
    assert not (out / "checkpoint").exists()
    assert main(["worldmodel", "head", "--model", str(tmp_path / "missing"), "--episodes", str(trained["episodes"]),
                 "--out", str(out)]) == 2
    json.dumps(capsys.readouterr().err)  # a message, not a traceback
