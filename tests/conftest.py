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


@pytest.fixture(scope="session")
def debug_detector_dir(tmp_path_factory):
    """The folder of a tiny learned detector (the debug preset's renders of the cabinet and drawer scenes, 20
    steps): what the acting stages see through by default (region.source = learned). Its boxes are poor; tests of
    the plumbing need only that they come from pixels."""
    from swim.detection.config import DetectorConfig
    from swim.eval.detector import make_detector

    out = tmp_path_factory.mktemp("detector")
    with torch_threads(1):
        make_detector(DetectorConfig.preset("debug"), ("cabinet", "drawer"), out, log=lambda s: None)
    return out


@pytest.fixture(scope="session")
def debug_detector(debug_detector_dir):
    """The tiny learned detector of :func:`debug_detector_dir`, loaded."""
    from swim.detection.learned import LearnedDetector

    return LearnedDetector.load(debug_detector_dir)


@pytest.fixture
def observe_boxes(debug_detector):
    """``observe_boxes(env, obs)``: ``obs`` of the SwimEnv ``env`` with the debug detector's boxes of the task's
    objects in its camera frame, as swim.hardware.detecting adds them on a robot."""
    def add(env, obs):
        frame = env.world.camera_rgb(debug_detector.input_size)
        return {**obs, "detection": debug_detector.detect(frame, env.task.objects).boxes}
    return add


@pytest.fixture(scope="session")
def debug_run(tmp_path_factory):
    """A finished debug `swim run` of SWIM in the cabinet (two trials, no continual round), with the agent folder it
    wrote in ``agent/``."""
    from swim.eval.benchmark import run
    from swim.eval.run_config import RunConfig

    out = tmp_path_factory.mktemp("run")
    cfg = RunConfig.preset("debug").with_overrides({"tasks": "cabinet", "agents": "swim", "continual_rounds": "0"})
    run(cfg, out, log=lambda m: None)
    return out
