"""swim.nn.precision: what auto resolves to (probe timings and CPU flags faked), the probe's cache, the one
vocabulary in every config and entry point (old spellings load), explicit precisions, and ``swim info``."""

import json

import pytest
import torch

from swim.nn import precision as P

FAST, SLOW = dict(float32_s=1.0, bfloat16_s=0.5), dict(float32_s=1.0, bfloat16_s=2.0)  # bf16 2x faster / 2x slower


def test_auto_picks_bf16_only_where_native_and_measured_faster(fake_cpu):
    fake_cpu(native=True, **FAST)
    c = P.choice("auto", "cpu")
    assert c["requested"] == "auto" and c["resolved"] == "bfloat16" and c["device"] == "cpu"
    assert c["probe"]["speedup"] == 2.0 and c["probe"]["cached"] is False
    assert P.dtype("auto") == torch.bfloat16
    fake_cpu(native=True, **SLOW)
    assert P.resolve("auto") == "float32" and "< 1.2x" in P.choice("auto")["reason"]
    fake_cpu(native=False, **FAST)  # no bf16 instructions: emulated, whatever a (faked) probe says
    assert P.resolve("auto", torch.device("cpu")) == "float32" and "emulated" in P.choice("auto")["reason"]


def test_auto_is_resolved_once_per_process_and_device_type(fake_cpu, monkeypatch):
    fake_cpu(native=True, **FAST)
    assert P.resolve("auto") == "bfloat16"
    monkeypatch.setattr(P, "native_bf16", lambda: (False, "changed"))
    assert P.resolve("auto") == "bfloat16"  # cached for this process
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda: False)
    assert P.choice("auto", "cuda:0")["resolved"] == "float32"  # its own device type
    P.clear_cache()
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda: True)
    assert P.resolve("auto", "cuda") == "bfloat16"
    assert P.resolve("auto", "meta") == "float32"  # no check for other devices


def test_probe_cache_is_written_reused_and_survives_corruption(fake_cpu, monkeypatch, tmp_path):
    fake_cpu(native=True, **FAST)
    P.resolve("auto")
    path = tmp_path / "precision.json"
    entries = json.loads(path.read_text())["entries"]
    (key, entry), = entries.items()
    assert "torch" in key and entry["float32_s"] == 1.0 and entry["bfloat16_s"] == 0.5

    def no_probe():
        raise AssertionError("the cached probe should be reused")

    P.clear_cache()
    monkeypatch.setattr(P, "probe_timings", no_probe)
    assert P.choice("auto")["probe"]["cached"] is True and P.resolve("auto") == "bfloat16"
    for corrupt in ("{not json", "[1, 2]", '{"entries": {"%s": {"float32_s": "x"}}}' % key, "\udcff"):
        fake_cpu(native=True, **SLOW)
        path.write_text(corrupt, errors="surrogateescape")
        assert P.resolve("auto") == "float32"  # ignored, measured again ...
        assert json.loads(path.read_text())["entries"][key]["bfloat16_s"] == 2.0  # ... and rewritten
    (tmp_path / "a_file").write_text("")
    fake_cpu(native=True, **FAST)
    monkeypatch.setenv(P.CACHE_ENV, str(tmp_path / "a_file" / "precision.json"))  # cannot be written: no crash
    assert P.resolve("auto") == "bfloat16"


def test_cache_location(monkeypatch, tmp_path):
    monkeypatch.delenv(P.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert P.cache_path() == tmp_path / "swim" / "precision.json"
    monkeypatch.setenv(P.CACHE_ENV, str(tmp_path / "mine.json"))
    assert P.cache_path() == tmp_path / "mine.json"


def test_swim_precision_forces_auto_only(fake_cpu, monkeypatch):
    fake_cpu(native=False, **SLOW)
    monkeypatch.setenv(P.ENV, "bf16")
    assert P.choice("auto") == {"requested": "auto", "resolved": "bfloat16", "device": "cpu",
                                "reason": f"forced by {P.ENV}", "probe": None, "float32_gemm": "aten"}
    assert P.resolve("float32") == "float32"  # explicit values stay as given
    monkeypatch.setenv(P.ENV, "fp16")
    with pytest.raises(ValueError, match="SWIM_PRECISION = 'fp16': choose auto, float32 or bfloat16"):
        P.resolve("auto")


def test_float32_gemm_kernel_is_onednn_only_where_measured_clearly_faster(fake_cpu, monkeypatch, tmp_path):
    fake_cpu(native=False, **SLOW, aten_s=2.2, onednn_s=1.0)  # an AMD CPU with AVX-512: MKL runs AVX2 code
    gemm = P.float32_gemm()
    assert gemm["kernel"] == "onednn" and gemm["probe"]["speedup"] == 2.2 and "2.20x" in gemm["reason"]
    assert P.choice("float32")["float32_gemm"] == "onednn" and "float32_gemm" not in P.choice("float32", "cuda")
    entries = json.loads((tmp_path / "precision.json").read_text())["entries"]
    (key, entry), = entries.items()  # its own entry in the probes' file, beside the bf16 probe's
    assert key.startswith("float32 gemm | ") and "torch" in key and entry["aten_s"] == 2.2 and entry["onednn_s"] == 1.0
    fake_cpu(native=False, **SLOW, aten_s=1.1, onednn_s=1.0)  # both on AVX2 code: within noise, stays aten
    assert P.gemm_kernel() == "aten" and f"< {P.GEMM_MIN_SPEEDUP}x" in P.float32_gemm()["reason"]
    P.clear_cache()
    monkeypatch.setattr(P, "gemm_probe_timings", lambda: pytest.fail("the cached GEMM probe should be reused"))
    assert P.gemm_kernel() == "aten" and P.float32_gemm()["probe"]["cached"] is True


def test_float32_gemm_forced_unavailable_and_misspelt(monkeypatch):
    real_check = P.onednn_linear
    monkeypatch.setenv(P.GEMM_ENV, "onednn")
    P.clear_cache()
    assert P.float32_gemm() == {"kernel": "onednn", "reason": f"forced by {P.GEMM_ENV}", "probe": None}
    monkeypatch.setattr(P, "onednn_linear", lambda: (False, "this torch build has no oneDNN"))
    P.clear_cache()
    with pytest.raises(ValueError, match="SWIM_FLOAT32_GEMM = onednn, but this torch build has no oneDNN: unset it"):
        P.gemm_kernel()
    monkeypatch.delenv(P.GEMM_ENV)
    P.clear_cache()
    assert P.float32_gemm() == {"kernel": "aten", "reason": "this torch build has no oneDNN", "probe": None}
    monkeypatch.setenv(P.GEMM_ENV, "mkl")
    P.clear_cache()
    with pytest.raises(ValueError, match="SWIM_FLOAT32_GEMM = 'mkl': choose auto, aten or onednn"):
        P.gemm_kernel()
    monkeypatch.setenv(P.GEMM_ENV, "aten")
    P.clear_cache()
    if torch.backends.mkldnn.is_available():  # the real check, on this machine's torch
        assert real_check() == (True, "")


def test_explicit_precisions_and_aliases():
    assert P.canonical("fp32") == "float32" and P.canonical("bf16") == "bfloat16" and P.canonical("auto") == "auto"
    with pytest.raises(ValueError, match="precision = 'fp16': choose auto, float32 or bfloat16"):
        P.canonical("fp16")
    assert P.choice("bf16") == {"requested": "bfloat16", "resolved": "bfloat16", "device": "cpu", "reason": "explicit",
                                "probe": None, "float32_gemm": "aten"}
    with P.autocast("bfloat16", "cpu"):
        assert torch.is_autocast_enabled("cpu") and (torch.ones(2, 2) @ torch.ones(2, 2)).dtype == torch.bfloat16
    with P.autocast("float32", "cpu"):
        assert not torch.is_autocast_enabled("cpu")
    with P.autocast("auto", "cpu"):  # the test session forces auto to float32
        assert not torch.is_autocast_enabled("cpu")


def _configs():
    from swim.affordance.config import AffordanceTrainConfig
    from swim.planning.config import PlanningConfig
    from swim.worldmodel.config import TrainConfig

    return [AffordanceTrainConfig, TrainConfig, PlanningConfig]


@pytest.mark.parametrize("cls", _configs(), ids=lambda c: c.__name__)
def test_every_precision_field_speaks_the_same_vocabulary(cls, tmp_path):
    from swim.config import ConfigError

    assert cls().precision == "auto"
    assert cls.preset("debug").precision == "float32"  # debug pins float32: deterministic tests
    assert cls(precision="bf16").precision == "bfloat16" and cls(precision="fp32").precision == "float32"
    assert cls().with_overrides({"precision": "bf16"}).precision == "bfloat16"
    assert cls.from_dict({**cls().to_dict(), "precision": "fp32"}).precision == "float32"
    old = tmp_path / "config.json"  # a config saved before the vocabulary was one
    old.write_text(json.dumps({**cls().to_dict(), "precision": "bf16"}))
    loaded = cls.load(old)
    assert loaded.precision == "bfloat16" and loaded.to_dict()["precision"] == "bfloat16"
    for bad in (lambda: cls(precision="fp16"), lambda: cls().with_overrides({"precision": "fp16"})):
        with pytest.raises(ConfigError, match=f"{cls.__name__}.precision = 'fp16'"):
            bad()
    with pytest.raises(ConfigError, match="choose auto, float32 or bfloat16"):
        cls(precision="fp16")


def test_old_saved_configs_of_composed_jobs_load(tmp_path):
    from swim.affordance.config import AffordanceConfig
    from swim.eval.run_config import RunConfig

    saved = RunConfig.preset("debug").to_dict()
    saved["affordance"]["train"]["precision"] = "bf16"
    saved["agent"]["planning"]["precision"] = "fp32"
    (tmp_path / "config.json").write_text(json.dumps(saved))
    run = RunConfig.load(tmp_path / "config.json")
    assert run.affordance.train.precision == "bfloat16" and run.agent.planning.precision == "float32"
    assert AffordanceConfig().with_overrides({"train.precision": "fp32"}).train.precision == "float32"


def test_entry_points_take_aliases():
    from swim.affordance import AffordanceConfig, AffordanceModel
    from swim.agents.policy import AffordancePolicy
    from swim.agents.view import WorldModelView
    from swim.cli.common import precision_arg
    from swim.features import CallableFeatures, FeatureError
    from swim.worldmodel import WorldModel, WorldModelConfig

    cfg = AffordanceConfig.preset("debug")
    assert AffordancePolicy((AffordanceModel(cfg.model), cfg), precision="bf16").precision == "bfloat16"
    assert AffordancePolicy((AffordanceModel(cfg.model), cfg)).precision == "auto"
    view = WorldModelView(WorldModel(WorldModelConfig.preset("debug")), "bf16")
    assert view.precision == "bfloat16" and view.choice["requested"] == "bfloat16"
    assert WorldModelView(WorldModel(WorldModelConfig.preset("debug"))).choice["requested"] == "auto"
    assert CallableFeatures(lambda x: x.flatten(1).float(), precision="fp32").precision == "float32"
    with pytest.raises(FeatureError, match="precision = 'half'"):
        CallableFeatures(lambda x: x, precision="half")
    assert precision_arg("bf16") == "bfloat16"


def test_cpu_name_carries_family_and_model(monkeypatch):
    from swim import machine

    monkeypatch.setattr(machine, "_cpuinfo", lambda: {"model name": "AMD EPYC", "cpu family": "26", "model": "2"})
    assert machine.cpu_id() == "family 26 model 2" and machine.cpu_name() == "AMD EPYC (family 26 model 2)"
    monkeypatch.setattr(machine, "_cpuinfo", lambda: {"hardware": "Apple M2"})  # no family numbers: the name alone
    assert machine.cpu_id() == "" and machine.cpu_name() == "Apple M2"
    described = machine.describe()
    assert described["cpu"] == "Apple M2" and described["torch_threads"] == torch.get_num_threads() and described["cores"] >= 1


def test_swim_info(fake_cpu, capsys, monkeypatch):
    from swim.cli.main import main

    fake_cpu(native=False, **SLOW)
    assert main(["info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert set(info["cpu"]["flags"]) == {"avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile"}
    assert info["cpu"]["torch_capability"] == torch.backends.cpu.get_cpu_capability() and info["cpu"]["model"]
    assert info["versions"]["torch"] == torch.__version__
    assert {"numpy", "mujoco", "scikit-learn", "safetensors", "opencv-python-headless"} <= set(info["versions"])
    assert info["precision"]["auto"]["cpu"]["resolved"] == "float32" and info["precision"]["probe"]["bfloat16_s"] == 2.0
    assert info["torch_threads"] == torch.get_num_threads() and info["python"] and "MUJOCO_GL" in info
    assert main(["info"]) == 0
    text = capsys.readouterr().out
    assert "precision auto on cpu: float32" in text and "cpu flags: avx2" in text
    assert "bfloat16 2000.00 ms" in text
    assert info["precision"]["float32_gemm"]["kernel"] == "aten" and "float32 linears: aten (forced by SWIM_FLOAT32_GEMM)" in text
