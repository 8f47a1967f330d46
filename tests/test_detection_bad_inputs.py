"""Bad inputs to the detectors, each refused in one line naming the file or field and the fix: learned-detector
folders that are missing, damaged, incomplete or of another model (G, W); open-vocabulary folders that are not a
transformers save_pretrained folder; a plug-in detector's NaN, misshapen, pixel or inverted boxes, refused where they
enter the robot's observations and G's region; and `swim detector detect` with a corrupt image or unknown names,
leaving no --out behind. Every input is written here, small: an untrained debug-preset BoxNet saved with
swim.training.checkpoint.save (no renders, no training)."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import sys
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import torch

from swim.agents.region import RegionConfig, RegionError, task_region
from swim.config import ConfigError
from swim.detection.base import DetectionError, Detections
from swim.detection.learned import LearnedDetector
from swim.detection.open_vocab import OpenVocabDetector
from swim.errors import SwimError
from swim.hardware.detecting import with_detector
from swim.training import checkpoint
from swim.training.checkpoint import CheckpointError

pytestmark = pytest.mark.usefixtures("one_torch_thread")
NAMES = ["cabinet", "knife"]


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> Path:
    """``det`` (a learned detector's training output: det/checkpoint), ``g`` and ``wm`` (G's and W's), untrained."""
    from swim.affordance.config import AffordanceConfig
    from swim.affordance.model import AffordanceModel
    from swim.detection.config import DetectorConfig
    from swim.detection.model import BoxNet
    from swim.worldmodel.config import WorldModelJobConfig
    from swim.worldmodel.model import WorldModel

    root = tmp_path_factory.mktemp("folders")
    torch.manual_seed(0)
    cfg = DetectorConfig.preset("debug")
    checkpoint.save(root / "det" / "checkpoint", config=cfg, model=BoxNet(cfg.model, NAMES), extra={"names": NAMES})
    g = AffordanceConfig.preset("debug")
    checkpoint.save(root / "g" / "checkpoint", config=g, model=AffordanceModel(g.model))
    w = WorldModelJobConfig.preset("debug")
    checkpoint.save(root / "wm" / "checkpoint", config=w, model=WorldModel(w.model))
    return root


def refused(call: Callable[[], object], error: type[BaseException], *parts: str) -> str:
    """The message of ``error`` raised by ``call``: one line holding each of ``parts``."""
    with pytest.raises(error) as info:
        call()
    message = str(info.value)
    assert isinstance(info.value, SwimError) and "\n" not in message, message
    for part in parts:
        assert part in message, f"{part!r} not in {message!r}"
    return message


# ---- learned-detector folders ----------------------------------------------------------------------------------
def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _edit_config(p: Path) -> None:
    cfg = json.loads(p.read_text())
    cfg["model"]["widths"] = [8, 8, 16, 32]  # a network the weights were not trained as
    p.write_text(json.dumps(cfg))


def _names(names: object) -> Callable[[Path], None]:
    def edit(p: Path) -> None:
        state = torch.load(p, weights_only=True)
        state["extra"] = {} if names is None else {"names": names}
        torch.save(state, p)
    return edit


DAMAGE = [  # file of det/checkpoint, what is done to it, the error, what its message says
    ("model.safetensors", _truncate, CheckpointError, ["model.safetensors: cannot load the weights", "train the detector again"]),
    ("model.safetensors", Path.unlink, CheckpointError, ["checkpoint: no model.safetensors", "train the detector again"]),
    ("config.json", Path.unlink, CheckpointError, ["checkpoint: no config.json"]),
    ("config.json", lambda p: p.write_text("{not json"), ConfigError,
     ["config.json: cannot read config", "train the detector again"]),
    ("config.json", _edit_config, CheckpointError,
     ["model.safetensors", "tensor(s) of another shape", "in the file", "train the detector again"]),
    ("state.pt", Path.unlink, CheckpointError, ["checkpoint: no state.pt", "train the detector again"]),
    ("state.pt", _truncate, CheckpointError, ["state.pt: not a readable training state", "train the detector again"]),
    ("state.pt", _names(None), DetectionError, ["state.pt: holds no object 'names'", "swim detector train --out"]),
    ("state.pt", _names(["cabinet", "knife", "can"]), CheckpointError,  # 3 names, weights of 2 classes
     ["'heatmap.bias': [2] in the file, [3]", "train the detector again"]),
]


@pytest.mark.parametrize("name, damage, error, parts", DAMAGE, ids=[f"{d[0]}-{i}" for i, d in enumerate(DAMAGE)])
def test_a_damaged_or_incomplete_detector_folder_is_refused_naming_the_file(folders, tmp_path, name, damage, error, parts):
    det = shutil.copytree(folders / "det", tmp_path / "det")
    damage(det / "checkpoint" / name)
    message = refused(lambda: LearnedDetector.load(det), error, *parts)
    assert str(det / "checkpoint") in message


def test_missing_file_and_other_models_folders_are_refused_as_detectors(folders, tmp_path):
    refused(lambda: LearnedDetector.load(tmp_path / "nope"), DetectionError, "nope: no such detector folder",
            "swim detector train --out")
    (tmp_path / "a_file").write_text("")
    refused(lambda: LearnedDetector.load(tmp_path / "a_file"), DetectionError, "a_file: is a file, not a detector folder")
    for other in ("g", "wm"):  # G's and W's training outputs passed as --detector
        refused(lambda: LearnedDetector.load(folders / other), DetectionError,
                f"{folders / other / 'checkpoint'}: not a learned detector", "not a DetectorConfig",
                "state.pt holds no object 'names'", "swim detector train --out")
    owl = tmp_path / "owl"  # transformers weights without --open-vocab
    owl.mkdir()
    (owl / "config.json").write_text(json.dumps({"model_type": "owlv2", "text_config": {}}))
    (owl / "model.safetensors").write_bytes(b"")
    refused(lambda: LearnedDetector.load(owl), DetectionError, "owl: not a learned detector", "no state.pt", "--open-vocab")
    assert LearnedDetector.load(folders / "det").names == tuple(NAMES)  # the folder or its checkpoint/ both load
    assert LearnedDetector.load(folders / "det" / "checkpoint").names == tuple(NAMES)


# ---- open-vocabulary weights folders -----------------------------------------------------------------------------
def test_a_swim_checkpoint_or_a_config_without_model_type_is_not_open_vocab_weights(folders, tmp_path):
    for given in (folders / "det", folders / "det" / "checkpoint", folders / "g"):
        refused(lambda: OpenVocabDetector.from_folder(given), DetectionError, f"weights {given}: a swim checkpoint",
                "without --open-vocab")
    (tmp_path / "config.json").write_text(json.dumps({"architectures": ["Something"]}))
    refused(lambda: OpenVocabDetector.from_folder(tmp_path), DetectionError, "config.json: no 'model_type'",
            "save_pretrained")
    (tmp_path / "config.json").write_text(json.dumps([1, 2]))
    refused(lambda: OpenVocabDetector.from_folder(tmp_path), DetectionError, "config.json: cannot be read")


def test_without_transformers_the_extra_comes_first_for_a_transformers_folder(folders, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "transformers", None)
    (tmp_path / "config.json").write_text(json.dumps({"model_type": "owlv2"}))
    (tmp_path / "model.safetensors").write_bytes(b"")
    refused(lambda: OpenVocabDetector.from_folder(tmp_path), DetectionError, "pip install 'swim[detect]'")
    # a folder that is no transformers folder at all is named as such: installing transformers would not help
    refused(lambda: OpenVocabDetector.from_folder(folders / "det"), DetectionError, "a swim checkpoint")
    refused(lambda: OpenVocabDetector.from_folder(tmp_path / "nope"), DetectionError, "nope: does not exist")


# ---- a detector's boxes, where they enter the robot's observations and the region -------------------------------
class StubRobot:
    """The least a robot offers DetectingRobot: reset, observe, its features and the detector's frame."""

    features: dict = {}

    def reset(self, seed: int) -> dict[str, np.ndarray]:
        return self.observe()

    def observe(self) -> dict[str, np.ndarray]:
        return {"rgb": np.zeros((32, 32, 3), np.uint8)}

    def detector_frame(self, size: int) -> np.ndarray:
        return np.zeros((size or 32, size or 32, 3), np.uint8)


class PlugIn:
    """A plug-in detector that answers what it is given to answer."""

    input_size = 0

    def __init__(self, answer: Callable[[tuple[str, ...]], object]) -> None:
        self.answer = answer

    def detect(self, rgb: np.ndarray, names) -> object:
        return self.answer(tuple(names))


def _forced(boxes: list[list[float]]) -> Callable[[tuple[str, ...]], object]:
    """Detections whose checked boxes were overwritten afterwards (a frozen dataclass can be forced)."""
    def answer(names: tuple[str, ...]) -> Detections:
        det = Detections(np.array([[0.1, 0.1, 0.5, 0.5]] * len(names)), np.full(len(names), 0.5), names)
        object.__setattr__(det, "boxes", np.array(boxes, np.float64))
        return det
    return answer


def _lookalike(boxes: object, scores: object = (0.5,)) -> Callable[[tuple[str, ...]], object]:
    return lambda names: type("Answer", (), {"boxes": boxes, "scores": scores, "names": names})()


PLUG_INS = [  # what the detector returns, what the error says
    (_forced([[0.1, np.nan, 0.5, 0.5]]), "NaN or infinite"),
    (_forced([[0.5, 0.1, 0.2, 0.5]]), "empty box (u1 <= u0 or v1 <= v0)"),
    (_forced([[10.0, 12.0, 40.0, 30.0]]), "outside the image's 0..1"),
    (_lookalike([[0.1, 0.1, 0.5, 0.5, 0.9]]), "boxes of shape (1, 5); expected (K, 4)"),
    (_lookalike(np.zeros((0, 4)), ()), "0 boxes, 0 scores and 1 names"),
    (_lookalike([[0.1, 0.1, 0.5, 0.5]], (3.2,)), "scores [3.2] outside 0..1"),
    (_lookalike([["a", "b", "c", "d"]]), "must be numbers"),
    (lambda names: np.array([[0.1, 0.1, 0.5, 0.5]]), "returned a ndarray, not Detections"),
    (lambda names: Detections(np.array([[0.1, 0.1, 0.5, 0.5]]), np.array([0.5]), ("mug",)),
     "returned boxes of ['mug'] when asked for ['can']"),
]


@pytest.mark.parametrize("answer, says", PLUG_INS, ids=[str(i) for i in range(len(PLUG_INS))])
def test_a_plug_in_detectors_bad_boxes_are_refused_as_they_enter_the_observation(answer, says):
    robot = with_detector(StubRobot(), PlugIn(answer), ("can",))  # type: ignore[arg-type]
    refused(lambda: robot.reset(0), DetectionError, f"detector {__name__}.PlugIn", says, "returns swim.detection.Detections")


def test_good_boxes_enter_the_observation_and_rounding_past_an_edge_is_clipped():
    answer = _lookalike([[0.1, 0.2, 1.0 + 1e-9, 0.6]])
    obs = with_detector(StubRobot(), PlugIn(answer), ("can",)).reset(0)  # type: ignore[arg-type]
    np.testing.assert_array_equal(obs["detection"], [[0.1, 0.2, 1.0, 0.6]])
    refused(lambda: Detections(np.array([[0.1, 0.2, 1.01, 0.6]]), np.array([0.5]), ("can",)), DetectionError,
            "outside the image's 0..1", "divide pixel coordinates by the image's width and height")


@pytest.mark.parametrize("boxes, says", [
    ([[0.1, np.nan, 0.5, 0.5]], "NaN or infinite"),
    (np.zeros((0, 4)), "shape (0, 4)"),
    ([[0.1, 0.1, 0.5]], "shape (1, 3)"),
    ([[12.0, 30.0, 40.0, 60.0]], "outside the image's 0..1"),
    ([[0.6, 0.1, 0.2, 0.5]], "u1 < u0 or v1 < v0"),
    ("a box", "not an array of numbers"),
])
def test_the_region_refuses_bad_boxes_before_any_crop(boxes, says):
    obs = {"rgb": np.zeros((32, 32, 3), np.uint8), "detection": boxes}
    refused(lambda: task_region(obs, None, RegionConfig()), RegionError, "obs['detection'] (region.source = learned)",
            says, "with_detector")
    one = task_region({**obs, "detection": np.array([0.25, 0.25, 0.75, 0.75])}, None, RegionConfig())  # one box (4,)
    assert one == pytest.approx((0.125, 0.125, 0.875, 0.875))


def test_names_the_learned_detector_does_not_know_are_refused_when_the_robot_is_wrapped(folders):
    detector = LearnedDetector.load(folders / "det")
    refused(lambda: with_detector(StubRobot(), detector, ("mug", "knife")), DetectionError,  # type: ignore[arg-type]
            "does not know ['mug']", "trained on ['cabinet', 'knife']")
    obs = with_detector(StubRobot(), detector, ("knife",)).reset(0)  # type: ignore[arg-type]
    assert obs["detection"].shape == (1, 4)


# ---- swim detector detect --------------------------------------------------------------------------------------
def _cli(argv: list[str]) -> tuple[int, list[str]]:
    from swim.cli.main import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, [line for line in err.getvalue().splitlines() if line.strip()]


def test_detect_refuses_a_corrupt_image_and_unknown_names_in_one_line_without_output(folders, tmp_path):
    from PIL import Image

    Image.fromarray(np.zeros((40, 48, 3), np.uint8)).save(tmp_path / "img.png")
    (tmp_path / "bad.png").write_bytes((tmp_path / "img.png").read_bytes()[:40])
    out = tmp_path / "new" / "boxes.png"
    base = ["detector", "detect", "--detector", str(folders / "det"), "--out", str(out)]
    for args, says in ((["--image", str(tmp_path / "bad.png"), "--objects", "knife"], "bad.png: cannot read the image"),
                       (["--image", str(tmp_path / "nope.png"), "--objects", "knife"], "nope.png: no such image file"),
                       (["--image", str(tmp_path / "img.png"), "--objects", "knife,mug"], "does not know ['mug']"),
                       (["--image", str(tmp_path / "img.png"), "--objects", "knife,"], "non-empty names"),
                       (["--image", str(tmp_path / "img.png")], "--image needs --objects")):
        rc, lines = _cli(base + args)
        assert rc == 2 and len(lines) == 1 and says in lines[0], lines
        assert not out.parent.exists()
    rc, lines = _cli(["detector", "detect", "--detector", str(folders / "g"), "--image", str(tmp_path / "img.png"),
                      "--objects", "knife", "--out", str(out)])
    assert rc == 2 and len(lines) == 1 and "not a learned detector" in lines[0] and not out.parent.exists()
    rc, lines = _cli(base + ["--image", str(tmp_path / "img.png"), "--objects", "knife"])
    assert rc == 0 and lines == [] and out.is_file()  # the good one: no warning on stderr either
