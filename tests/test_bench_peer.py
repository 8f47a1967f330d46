"""benchmarks/bench_peer.py without the peer: it refuses to run, naming DREAMER_TORCH, when the variable is
unset or does not point at a dreamerv3-torch checkout (before it builds or times anything)."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def bench_peer(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))  # the script imports bench_worldmodel beside it
    return importlib.import_module("bench_peer")


def _exit_message(bench_peer) -> str:
    with pytest.raises(SystemExit) as exc:
        bench_peer.main(["--reps", "1"])
    return str(exc.value.code)


def test_unset_variable_is_named(bench_peer, monkeypatch):
    monkeypatch.delenv("DREAMER_TORCH", raising=False)
    msg = _exit_message(bench_peer)
    assert "DREAMER_TORCH" in msg and "not set" in msg


def test_missing_path_is_named(bench_peer, monkeypatch, tmp_path):
    missing = tmp_path / "no-such-checkout"
    monkeypatch.setenv("DREAMER_TORCH", str(missing))
    msg = _exit_message(bench_peer)
    assert "DREAMER_TORCH" in msg and str(missing) in msg and "models.py" in msg


def test_folder_without_the_peer_is_named(bench_peer, monkeypatch, tmp_path):
    (tmp_path / "models.py").write_text("")  # a partial checkout: the other files are named
    monkeypatch.setenv("DREAMER_TORCH", str(tmp_path))
    msg = _exit_message(bench_peer)
    assert "DREAMER_TORCH" in msg and "networks.py" in msg and "configs.yaml" in msg and "models.py," not in msg


def test_flop_count_includes_onednn_linears(bench_peer, monkeypatch):
    import torch

    from swim.nn import precision as P
    from swim.nn.linear import linear

    if not P.onednn_linear()[0]:
        pytest.skip(P.onednn_linear()[1])
    monkeypatch.setenv(P.GEMM_ENV, "onednn")
    P.clear_cache()
    assert P.gemm_kernel() == "onednn"  # resolved before counting (the resolution's own check multiplies)
    x, w = torch.randn(256, 1024), torch.randn(1024, 1024)
    with torch.inference_mode():  # a rollout's GEMM, which torch's counter alone puts at 0
        assert bench_peer.flops(lambda: linear(x, w)) == 2 * 256 * 1024 * 1024
    P.clear_cache()
