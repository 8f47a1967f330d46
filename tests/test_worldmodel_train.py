"""W's data and training: streaming, batching, bitwise checkpoints and resume, DDP equivalence, the CLI."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp
from PIL import Image

from swim import actions as A
from swim.cli.main import main
from swim.data.clips import ClipWriter
from swim.data.npz import DataFormatError
from swim.training.metrics import read_metrics
from swim.worldmodel.config import WorldModelJobConfig
from swim.worldmodel.model import WorldModel
from swim.worldmodel.data import ClipSequences, EpisodeSequences, batch_positions, collate
from swim.synthetic.squares import write_clips, write_episodes
from swim.worldmodel.train import TrainingError, load, train

os.environ["SWIM_PROGRESS"] = "0"
JOB = WorldModelJobConfig.preset("debug")


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("wmdata")
    return {
        "clips": write_clips(root / "clips", 12, size=24),
        "episodes": write_episodes(root / "episodes", 5, size=20, steps=(2, 3)),
    }


def weights(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def test_clip_sequences(data: dict[str, Path]) -> None:
    src = ClipSequences(str(data["clips"]), 16, (0.3, 1.2))
    item = src.load(0, np.random.default_rng(0))
    assert item.frames.shape == (3, 16, 16, 3) and item.actions.shape == (2, 9)
    assert np.all(item.actions[:, 0] == A.MODE_AFFORDANCE)
    assert np.all((item.actions[:, 5] >= 0.3) & (item.actions[:, 5] <= 1.2))
    A.validate(item.actions, A.HUMAN)  # rotations from the paper's set, pixels on the image
    again = src.load(0, np.random.default_rng(0))
    assert np.array_equal(item.actions, again.actions)
    other = src.load(0, np.random.default_rng(1))
    assert not np.array_equal(item.actions[:, 5], other.actions[:, 5])  # depth re-sampled per draw
    np.testing.assert_array_equal(item.actions[:, 3:5], src.data[0].action_pixels)


def test_streamed_from_disk(data: dict[str, Path], tmp_path: Path) -> None:
    # the source keeps paths, not arrays: a record removed after indexing fails when read
    root = write_clips(tmp_path / "c", 2, size=16)
    src = ClipSequences(str(root), 16)
    src.data.paths[1].unlink()
    src.load(0, np.random.default_rng(0))
    with pytest.raises(DataFormatError):
        src.load(1, np.random.default_rng(0))


def test_episode_windows_rewards_and_padding(data: dict[str, Path]) -> None:
    def reward_fn(i: int, ep):  # type: ignore[no-untyped-def]
        r = np.arange(ep.rgb.shape[0], dtype=np.float32)
        return r, r > 1, ep.rgb[-1]

    src = EpisodeSequences([str(data["episodes"])], 16, seq_len=4, reward_fn=reward_fn)
    item = src.load(0, np.random.default_rng(3))
    assert item.frames.shape == (4, 16, 16, 3) and item.actions.shape == (3, 9)
    clips = ClipSequences(str(data["clips"]), 16)
    short = clips.load(0, np.random.default_rng(0))
    short.frames = short.frames[:2]
    short.actions = short.actions[:1]
    b = collate([item, short])
    assert b["images"].shape == (2, 4, 3, 16, 16) and b["actions"].shape == (2, 3, 9)
    assert b["mask"].tolist() == [[True] * 4, [True, True, False, False]]
    assert b["reward_mask"][1].sum() == 0 and torch.equal(b["reward"][0], torch.from_numpy(item.reward))
    # the goal image travels beside the labels, at the model's size; the clip without labels gets none
    assert b["goal"].shape == (2, 3, 16, 16) and torch.equal(b["goal"][0], torch.from_numpy(item.goal).permute(2, 0, 1))
    assert not b["goal"][1].any()
    unlabelled_goal = dict(vars(item), goal=None)
    with pytest.raises(DataFormatError, match="without a goal image"):
        collate([item, type(item)(**unlabelled_goal)])


def test_batch_order_is_a_function_of_step() -> None:
    epoch = np.concatenate([batch_positions(10, 5, s, seed=3) for s in range(2)])
    assert sorted(epoch.tolist()) == list(range(10))  # every sequence once per epoch
    assert np.array_equal(batch_positions(10, 5, 7, 3), batch_positions(10, 5, 7, 3))
    assert not np.array_equal(batch_positions(10, 10, 0, 3), batch_positions(10, 10, 1, 3))


def test_empty_data_sets_give_clear_errors(tmp_path: Path) -> None:
    ClipWriter(tmp_path / "empty_clips")
    with pytest.raises(DataFormatError, match="no affordance clips"):
        ClipSequences(str(tmp_path / "empty_clips"), 16)
    write_episodes(tmp_path / "empty_eps", 0)
    with pytest.raises(DataFormatError, match="no episodes"):
        EpisodeSequences([str(tmp_path / "empty_eps")], 16, 4)


def test_checkpoint_round_trip_is_bitwise(data: dict[str, Path], tmp_path: Path) -> None:
    result = train(JOB, ClipSequences(str(data["clips"]), 16), tmp_path / "run")
    assert result.precision["requested"] == "float32" and result.precision["resolved"] == "float32"  # debug pins float32
    loaded, _ = load(tmp_path / "run")
    for k, v in weights(result.model).items():
        assert torch.equal(v, loaded.state_dict()[k]), k
    imgs = torch.randint(0, 256, (2, 3, 16, 16), dtype=torch.uint8)
    assert torch.equal(result.model.features(imgs), loaded.features(imgs))


def test_interrupted_training_resumes_bitwise(data: dict[str, Path], tmp_path: Path) -> None:
    src = EpisodeSequences([str(data["episodes"])], 16, seq_len=4)
    straight = train(JOB, src, tmp_path / "straight")

    def crash(step: int) -> None:
        if step == 4:  # one step after the checkpoint of iteration 1 (3 batches per iteration)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(JOB, src, tmp_path / "resumed", on_step=crash)
    resumed = train(JOB, src, tmp_path / "resumed")
    assert resumed.step == straight.step == 6
    for k, v in weights(straight.model).items():
        assert torch.equal(v, resumed.model.state_dict()[k]), k
    assert read_metrics(tmp_path / "straight") == read_metrics(tmp_path / "resumed")
    # a rerun after the end trains nothing more; other settings in the same folder are refused
    assert train(JOB, src, tmp_path / "resumed").step == 6
    with pytest.raises(TrainingError, match="other settings"):
        train(JOB.with_overrides({"train.lr": "1e-3"}), src, tmp_path / "resumed")


def _ddp_worker(rank: int, world: int, port: int, clips: str, out: str, job: WorldModelJobConfig = JOB) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE=str(world), RANK=str(rank),
                      LOCAL_RANK=str(rank), SWIM_PROGRESS="0")
    torch.set_num_threads(1)
    from safetensors.torch import save_file

    from swim.training.distributed import shutdown

    result = train(job, ClipSequences(clips, 16), Path(out) / "run")
    save_file(result.model.state_dict(), str(Path(out) / f"rank{rank}.safetensors"))
    shutdown()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ddp_two_processes_equal_one(data: dict[str, Path], tmp_path: Path) -> None:
    from safetensors.torch import load_file

    single = train(JOB, ClipSequences(str(data["clips"]), 16), tmp_path / "single").model.state_dict()
    mp.spawn(_ddp_worker, args=(2, _free_port(), str(data["clips"]), str(tmp_path)), nprocs=2, join=True)
    r0 = load_file(str(tmp_path / "rank0.safetensors"))
    r1 = load_file(str(tmp_path / "rank1.safetensors"))
    for k, v in single.items():
        assert torch.equal(r0[k], r1[k]), k
        torch.testing.assert_close(r0[k], v, atol=1e-5, rtol=1e-4)
    # and training moved the weights (the comparison is not between two initialisations)
    torch.manual_seed(JOB.train.seed)
    init = WorldModel(JOB.model).state_dict()
    moved = [not torch.equal(init[k], v) for k, v in single.items() if not k.startswith("reward_head")]
    assert all(moved)  # (the reward head gets no reward here, so it stays put)


def test_cli_pretrain_finetune_rollout(data: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pre, fine, png = tmp_path / "pre", tmp_path / "fine", tmp_path / "rollout.png"
    assert main(["worldmodel", "pretrain", "--clips", str(data["clips"]), "--out", str(pre), "--preset", "debug"]) == 0
    assert json.loads(capsys.readouterr().out)["step"] == 6
    # synthetic episodes have no simulated task, so no goal image to label rewards with: a clear error, then none
    assert main(["worldmodel", "finetune", "--episodes", str(data["episodes"]), "--init", str(pre), "--out", str(fine),
                 "--preset", "debug"]) == 2
    assert "--rewards none" in capsys.readouterr().err
    assert main(["worldmodel", "finetune", "--episodes", str(data["episodes"]), "--init", str(pre), "--out", str(fine),
                 "--preset", "debug", "--set", "train.pictures=true", "--rewards", "none"]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in (fine / "pictures").iterdir()) == ["step_00000003.png", "step_00000006.png"]
    keys = read_metrics(fine)[0]
    assert {"train/loss/image", "train/loss/kl", "train/loss/reward"} <= set(keys)
    assert (fine / "tb").is_dir()
    assert main(["worldmodel", "rollout", "--model", str(fine), "--episodes", str(data["episodes"]), "--out", str(png),
                 "--count", "2"]) == 0
    img = np.asarray(Image.open(png))
    assert img.shape[0] == 2 + 6 * (16 + 2)  # 2 episodes x (real, reconstruction, imagination) rows
    # a mismatched --init is refused with a message that says what to do
    assert main(["worldmodel", "finetune", "--episodes", str(data["episodes"]), "--init", str(pre), "--out",
                 str(tmp_path / "bad"), "--preset", "debug", "--set", "model.deter=8", "--rewards", "none"]) == 2
    assert "model config differs" in capsys.readouterr().err


def test_cli_empty_clips_is_a_clean_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ClipWriter(tmp_path / "clips")
    assert main(["worldmodel", "pretrain", "--clips", str(tmp_path / "clips"), "--out", str(tmp_path / "o"),
                 "--preset", "debug"]) == 2
    err = capsys.readouterr().err
    assert "no affordance clips" in err and "swim extract" in err


def _items(lengths: tuple[int, ...], size: int = 16) -> list:
    """Sequences of the given lengths with reward labels (some frames unlabelled) and goal images."""
    from swim.worldmodel.data import SequenceItem

    rng = np.random.default_rng(0)
    return [SequenceItem(rng.integers(0, 256, (n, size, size, 3), dtype=np.uint8), rng.random((n - 1, A.DIM), np.float32),
                         rng.random(n).astype(np.float32), rng.random(n) > 0.3, goal=rng.integers(0, 256, (size, size, 3), dtype=np.uint8))
            for n in lengths]


@pytest.mark.parametrize("micro", [1, 2])
@pytest.mark.parametrize("over", [{}, {"model.encoder": "nvae"}])
def test_micro_batches_accumulate_the_whole_batchs_gradient(micro: int, over: dict[str, str]) -> None:
    """Sequences of unequal lengths (padding differs per micro-batch), every loss term on (the open-loop ones
    included), GroupNorm / LayerNorm in the NVAE: the accumulated gradient and the loss equal the whole batch's."""
    from swim.training.distributed import DistInfo
    from swim.worldmodel.train import _accumulate

    job = JOB.with_overrides({"model.reward_goal": "true", "train.open_loop_scale": "1.0", **over})
    torch.manual_seed(0)
    model = WorldModel(job.model)
    opt = torch.optim.Adam(model.parameters())
    items = _items((4, 2, 4, 3, 4))
    noise = [torch.randn(4, model.rssm.noise_shape(), generator=torch.Generator().manual_seed(i)) for i in range(len(items))]
    info = DistInfo(rank=0, world_size=1, local_rank=0, device=torch.device("cpu"))
    whole = _accumulate(model, items, noise, job.train, info, opt)
    g_whole = {k: p.grad.clone() for k, p in model.named_parameters() if p.grad is not None}
    parts = _accumulate(model, items, noise, job.train.with_overrides({"micro_batch": str(micro)}), info, opt)
    g_parts = {k: p.grad.clone() for k, p in model.named_parameters() if p.grad is not None}
    assert g_whole.keys() == g_parts.keys() and len(g_whole) > 10
    for k in g_whole:
        torch.testing.assert_close(g_parts[k], g_whole[k], atol=1e-6, rtol=1e-4, msg=k)
    for k in ("loss/total", "loss/image", "loss/kl", "loss/reward", "loss/open_kl", "loss/open_reward", "image_mse"):
        torch.testing.assert_close(parts[k], whole[k], atol=1e-6, rtol=1e-5, msg=k)
    assert float(whole["loss/open_kl"]) > 0 and float(whole["loss/reward"]) > 0  # the terms compared are on


def test_a_micro_batched_run_trains_as_the_whole_batch(data: dict[str, Path], tmp_path: Path) -> None:
    whole = train(JOB, ClipSequences(str(data["clips"]), 16), tmp_path / "whole").model.state_dict()
    job = JOB.with_overrides({"train.micro_batch": "1"})
    parts = train(job, ClipSequences(str(data["clips"]), 16), tmp_path / "parts").model.state_dict()
    for k, v in whole.items():
        torch.testing.assert_close(parts[k], v, atol=1e-5, rtol=1e-4, msg=k)


@pytest.mark.parametrize("first, then", [(1, 2), (2, 1)])
def test_training_resumes_across_process_counts(data: dict[str, Path], tmp_path: Path, first: int, then: int) -> None:
    """Iteration 1 with ``first`` processes, iteration 2 resumed from its checkpoint with ``then``: the weights of two
    iterations in one process (the batch order and noise depend only on (seed, step, position), not on the ranks)."""
    from safetensors.torch import load_file

    clips = str(data["clips"])
    straight = train(JOB, ClipSequences(clips, 16), tmp_path / "straight").model.state_dict()
    one = JOB.with_overrides({"train.iterations": "1"})
    for processes, job in ((first, one), (then, JOB)):
        if processes == 1:
            train(job, ClipSequences(clips, 16), tmp_path / "run")
        else:
            mp.spawn(_ddp_worker, args=(processes, _free_port(), clips, str(tmp_path), job), nprocs=processes, join=True)
    resumed = load(tmp_path / "run")[0].state_dict() if then == 1 else load_file(str(tmp_path / "rank0.safetensors"))
    for k, v in straight.items():
        torch.testing.assert_close(resumed[k], v, atol=1e-5, rtol=1e-4, msg=k)


class _FakePeak:
    """Peaks of 1 GiB for a pass over one sequence, 0.5 GiB more for each further one (the batch's sizes, not the
    machine's, decide them in this test)."""

    passes: list[int] = []

    def __init__(self, device) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        n = len(_FakePeak.passes) + 1
        _FakePeak.passes.append(n)
        self.peak = (1 << 30) + (n - 1) * (1 << 29)


@pytest.mark.parametrize("memory_gib, want", [(1000.0, 0), (2.5, 2), (1.8, 1)])
def test_auto_micro_batch_takes_the_most_sequences_that_fit(monkeypatch, memory_gib: float, want: int) -> None:
    """80% of 2.5 GiB = 2 GiB holds a pass of 2 sequences (1.5 GiB + Adam's state), not of 3 (2 GiB + Adam's); 1000
    GiB holds the whole batch (0: one pass); 1.8 GiB one sequence a pass; 1 GiB not even that."""
    from swim.training.distributed import DistInfo
    from swim.worldmodel import train as T

    monkeypatch.setattr(T, "PeakMemory", _FakePeak)
    monkeypatch.setattr(T, "memory_bytes", lambda device: int(memory_gib * 2**30))
    _FakePeak.passes = []
    torch.manual_seed(0)
    model = WorldModel(JOB.model)
    opt = torch.optim.Adam(model.parameters())
    items = _items((4, 2, 4, 3, 4))
    noise = [torch.randn(4, model.rssm.noise_shape()) for _ in items]
    info = DistInfo(rank=0, world_size=1, local_rank=0, device=torch.device("cpu"))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    assert T.auto_micro_batch(model, model, items, noise, JOB.train, info, opt) == want
    assert all(torch.equal(v, model.state_dict()[k]) for k, v in before.items())  # measuring trains nothing
    assert all(p.grad is None for p in model.parameters())
    monkeypatch.setattr(T, "memory_bytes", lambda device: 1 << 30)
    with pytest.raises(TrainingError, match="one sequence of 4 frames needs"):
        T.auto_micro_batch(model, model, items, noise, JOB.train, info, opt)


def test_auto_micro_batch_trains_as_the_whole_batch(data: dict[str, Path], tmp_path: Path, monkeypatch) -> None:
    """On this machine the debug batch fits: auto is one pass, bitwise the default run. With a device that holds two
    sequences a pass, the run takes two and trains as the whole batch, to float32 rounding."""
    from swim.worldmodel import train as T

    clips = str(data["clips"])
    whole = train(JOB, ClipSequences(clips, 16), tmp_path / "whole")
    auto = train(JOB.with_overrides({"train.micro_batch": "auto"}), ClipSequences(clips, 16), tmp_path / "auto")
    assert JOB.with_overrides({"train.micro_batch": "auto"}).train.micro_batch == T.AUTO
    assert auto.metrics["train/micro_batch"] == 0.0
    for k, v in whole.model.state_dict().items():
        assert torch.equal(auto.model.state_dict()[k], v), k
    monkeypatch.setattr(T, "PeakMemory", _FakePeak)
    monkeypatch.setattr(T, "memory_bytes", lambda device: int(2.5 * 2**30))
    _FakePeak.passes = []
    small = train(JOB.with_overrides({"train.micro_batch": "auto"}), ClipSequences(clips, 16), tmp_path / "small")
    assert small.metrics["train/micro_batch"] == 2.0 and len(_FakePeak.passes) == 2  # measured once, at the first step
    for k, v in whole.model.state_dict().items():
        torch.testing.assert_close(small.model.state_dict()[k], v, atol=1e-5, rtol=1e-4, msg=k)
