from dataclasses import dataclass

import numpy as np
import pytest
import torch

from swim.config import Config
from swim.training import checkpoint
from swim.training.metrics import MetricsWriter, read_metrics
from swim.training.rng import seed_everything


@dataclass(frozen=True)
class Tiny(Config):
    width: int = 3


def test_checkpoint_restores_weights_optimiser_and_rng(tmp_path):
    seed_everything(0)
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    model(torch.randn(4, 3)).sum().backward()
    opt.step()
    checkpoint.save(tmp_path / "ck", config=Tiny(), model=model, optimizer=opt, step=7, extra={"epoch": 2})
    expected = (torch.rand(3), np.random.rand(2))

    model2 = torch.nn.Linear(3, 2)
    opt2 = torch.optim.Adam(model2.parameters(), lr=1e-2)
    state = checkpoint.load(tmp_path / "ck", model2, opt2)
    assert state.step == 7 and state.extra == {"epoch": 2}
    for a, b in zip(model.state_dict().values(), model2.state_dict().values()):
        assert torch.equal(a, b)
    assert torch.equal(torch.rand(3), expected[0]) and np.array_equal(np.random.rand(2), expected[1])
    assert opt2.state_dict()["state"][0]["step"] == opt.state_dict()["state"][0]["step"]
    assert checkpoint.read_config(tmp_path / "ck", Tiny) == Tiny()


def test_a_flipped_byte_in_the_weights_data_is_refused_naming_the_file(tmp_path, capsys):
    """safetensors checks its header, not its data: the checkpoint's sha256 manifest finds a byte flipped there."""
    from swim.manifest import ManifestError

    model = torch.nn.Linear(64, 64)
    checkpoint.save(tmp_path / "ck", config=Tiny(), model=model)
    weights = tmp_path / "ck" / checkpoint.WEIGHTS
    data = bytearray(weights.read_bytes())
    data[-5] ^= 0x01  # inside the last tensor's data
    weights.write_bytes(bytes(data))
    with pytest.raises(ManifestError, match=r"model\.safetensors: its sha256 differs"):
        checkpoint.load_weights(tmp_path / "ck", torch.nn.Linear(64, 64))
    # a checkpoint from before manifests still loads, with one note
    (tmp_path / "ck" / "manifest.json").unlink()
    checkpoint.load_weights(tmp_path / "ck", torch.nn.Linear(64, 64))
    assert "no manifest.json" in capsys.readouterr().err


def test_incomplete_checkpoint_is_an_error(tmp_path):
    (tmp_path / "ck").mkdir()
    with pytest.raises(checkpoint.CheckpointError, match="not a complete checkpoint"):
        checkpoint.load(tmp_path / "ck", torch.nn.Linear(1, 1))


def test_metrics_resume_drops_lines_after_the_checkpoint(tmp_path):
    w = MetricsWriter(tmp_path, tensorboard=False)
    for s in range(1, 6):
        w.write(s, {"train/loss": 1.0 / s})
    w = MetricsWriter(tmp_path, resume_step=3, tensorboard=False)
    w.write(4, {"train/loss": 0.1})
    assert [m["step"] for m in read_metrics(tmp_path)] == [1, 2, 3, 4]
    with pytest.raises(FloatingPointError, match="train/loss"):
        w.write(5, {"train/loss": float("nan")})
