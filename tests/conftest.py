import pytest

from swim.planning.cem import torch_threads


@pytest.fixture(scope="session", autouse=True)
def precision_env(tmp_path_factory):
    """No test reads or writes the user's precision cache, and none depends on the host CPU: ``auto`` resolves
    to float32 and float32 linears run on aten's kernel (tests of ``auto`` and of the kernels unset these and
    fake the probes, tests/test_precision.py, or force oneDNN, tests/test_linear.py)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SWIM_PRECISION_CACHE", str(tmp_path_factory.mktemp("precision") / "precision.json"))
        mp.setenv("SWIM_PRECISION", "float32")
        mp.setenv("SWIM_FLOAT32_GEMM", "aten")
        yield


@pytest.fixture
def fake_cpu(monkeypatch, tmp_path):
    """``auto`` resolved afresh on a faked CPU, with the probe's cache in tmp_path:
    ``fake_cpu(native=True, float32_s=1.0, bfloat16_s=0.5)`` fakes the flag check and the probe's timings
    (and empties the cache, so they are what the next resolution sees); ``aten_s=..., onednn_s=...`` fake the
    float32 GEMM probe's and leave the kernel to it."""
    from swim.nn import precision as P

    monkeypatch.delenv(P.ENV, raising=False)
    cache = tmp_path / "precision.json"
    monkeypatch.setenv(P.CACHE_ENV, str(cache))

    def fake(native: bool, float32_s: float, bfloat16_s: float, aten_s: float | None = None,
             onednn_s: float | None = None) -> None:
        cache.unlink(missing_ok=True)
        monkeypatch.setattr(P, "native_bf16", lambda: (native, "faked flags"))
        monkeypatch.setattr(P, "probe_timings", lambda: {"float32_s": float32_s, "bfloat16_s": bfloat16_s})
        if aten_s is not None:  # the float32 GEMM probe too, and the kernel left to it
            monkeypatch.delenv(P.GEMM_ENV, raising=False)
            monkeypatch.setattr(P, "onednn_linear", lambda: (True, ""))
            monkeypatch.setattr(P, "gemm_probe_timings", lambda: {"aten_s": aten_s, "onednn_s": onednn_s})
        P.clear_cache()

    yield fake
    P.clear_cache()


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny models: a second intra-op thread only adds synchronisation (very slow on a loaded machine)."""
    with torch_threads(1):
        yield
