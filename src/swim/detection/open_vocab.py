"""Open-vocabulary detection for real robots: OWLv2 or Grounding DINO from a local weights folder (``swim[detect]``).

:class:`OpenVocabDetector` finds objects named in words in a camera's full RGB frame (any size, ``input_size`` 0).
It wraps a ``transformers`` checkpoint saved with ``save_pretrained`` (model and processor in one folder,
safetensors weights); the folder's ``config.json`` says which model it is (``model_type`` ``owlv2``,
``grounding-dino`` or ``mm-grounding-dino``). Nothing is downloaded: the folder is read with
``local_files_only=True``, so a robot computer without internet runs it (docs/real-robot.md says how to fetch the
weights on another machine).

Each name becomes a prompt (``template``, ``"a photo of a {name}"`` for OWLv2, ``"{name}"`` for Grounding DINO) and
gets exactly one box: among the model's boxes whose best prompt is this one and whose score passes ``threshold``,
the highest-scoring; when there is none, the box that scores highest for the prompt anyway, with its low score.
The caller decides by the score. Boxes are normalised to the input image's width and height (OWLv2 pads the image
to a square at the bottom or right before it predicts; that is undone here).
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np
import torch

from swim.detection.base import DetectionError, Detections, check_image, check_names
from swim.errors import reason
from swim.training import checkpoint

INSTALL_HINT = "pip install 'swim[detect]'"
OWLV2 = "owlv2"
GROUNDING_DINO = ("grounding-dino", "mm-grounding-dino")
MODEL_TYPES = (OWLV2, *GROUNDING_DINO)
DEFAULT_TEMPLATES = {OWLV2: "a photo of a {name}", "grounding-dino": "{name}", "mm-grounding-dino": "{name}"}
# the scores each family's own examples keep a box at
DEFAULT_THRESHOLDS = {OWLV2: 0.1, "grounding-dino": 0.25, "mm-grounding-dino": 0.25}
WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json")
FETCH_HINT = ("save a checkpoint there on a machine with internet (docs/real-robot.md, 'Detecting the task's object "
              "on a real robot') and copy the folder")


def _transformers() -> Any:
    """The ``transformers`` module, or a :class:`DetectionError` naming the extra that installs it."""
    try:
        import transformers
    except ImportError as exc:
        raise DetectionError(f"the open-vocabulary detector needs the Python module 'transformers', which is not "
                             f"installed ({exc}); install it with: {INSTALL_HINT}") from exc
    return transformers


@contextlib.contextmanager
def _quiet_loading(transformers: Any) -> Iterator[None]:
    """No per-tensor progress bar while a local folder loads (it takes a second); the setting is put back."""
    logging = transformers.utils.logging
    was = logging.is_progress_bar_enabled()
    logging.disable_progress_bar()
    try:
        yield
    finally:
        if was:
            logging.enable_progress_bar()


def read_model_type(folder: str | Path) -> str:
    """The ``model_type`` of a weights folder's ``config.json``, checked to be one this backend runs and to have
    safetensors weights; otherwise a one-line :class:`DetectionError` naming the folder and the fix."""
    path = Path(folder).expanduser()
    if not path.is_dir():
        what = "is a file, not a folder" if path.exists() else "does not exist"
        raise DetectionError(f"open-vocabulary detector weights {path}: {what}; give the folder that save_pretrained "
                             f"wrote (config.json, model.safetensors, the processor's files): {FETCH_HINT}")
    if checkpoint.exists(path) or checkpoint.exists(path / "checkpoint"):
        raise DetectionError(f"open-vocabulary detector weights {path}: a swim checkpoint ({checkpoint.CONFIG}, "
                             f"{checkpoint.WEIGHTS}, {checkpoint.STATE}), not a folder save_pretrained wrote; a learned "
                             "detector's folder goes without --open-vocab (region.source = learned), else "
                             f"{FETCH_HINT}")
    config = path / "config.json"
    if not config.is_file():
        raise DetectionError(f"open-vocabulary detector weights {path}: no config.json; this is not a folder that "
                             f"save_pretrained wrote: {FETCH_HINT}")
    try:
        model_type = json.loads(config.read_text()).get("model_type")
    except (OSError, ValueError, AttributeError) as exc:
        raise DetectionError(f"open-vocabulary detector weights {config}: cannot be read ({reason(exc)}); "
                             f"{FETCH_HINT}") from exc
    if model_type is None:
        raise DetectionError(f"open-vocabulary detector weights {config}: no 'model_type'; not the config of a "
                             f"transformers model (save_pretrained writes it): {FETCH_HINT}")
    if model_type not in MODEL_TYPES:
        raise DetectionError(f"open-vocabulary detector weights {path}: model_type {model_type!r} in config.json; "
                             f"this backend runs {', '.join(MODEL_TYPES)} (e.g. google/owlv2-base-patch16-ensemble): "
                             f"{FETCH_HINT}")
    if not any((path / name).is_file() for name in WEIGHT_FILES):
        pickled = sorted(p.name for p in path.glob("*.bin")) + sorted(p.name for p in path.glob("*.pt*"))
        found = f"only pickled weights ({', '.join(pickled)}), which swim does not load" if pickled else "no weights"
        raise DetectionError(f"open-vocabulary detector weights {path}: {found}; it needs model.safetensors: load the "
                             f"checkpoint on another machine and save it there with save_pretrained (safetensors by "
                             f"default), or {FETCH_HINT}")
    return model_type


class OpenVocabDetector:
    """A :class:`swim.detection.base.Detector` on OWLv2 or Grounding DINO (module docstring). Build it with
    :meth:`from_folder`; the constructor takes an already loaded ``transformers`` model and processor."""

    input_size = 0  # any size: the camera's full frame

    def __init__(self, model: Any, processor: Any, model_type: str, *, device: str | torch.device = "cpu",
                 threshold: float | None = None, template: str | None = None, source: str = "") -> None:
        if model_type not in MODEL_TYPES:
            raise DetectionError(f"open-vocabulary detector: model_type {model_type!r}; one of "
                                 f"{', '.join(MODEL_TYPES)}")
        self.model_type = model_type
        self.threshold = float(DEFAULT_THRESHOLDS[model_type] if threshold is None else threshold)
        if not 0.0 <= self.threshold <= 1.0:
            raise DetectionError(f"open-vocabulary detector: threshold {self.threshold}; a score in 0..1 (e.g. 0.1)")
        self.template = DEFAULT_TEMPLATES[model_type] if template is None else template
        if "{name}" not in self.template:
            raise DetectionError(f"open-vocabulary detector: prompt template {self.template!r} has no '{{name}}'; "
                                 "e.g. 'a photo of a {name}'")
        try:
            self.device = torch.device(device)
        except (RuntimeError, TypeError) as exc:
            raise DetectionError(f"open-vocabulary detector: device {device!r} ({reason(exc)}); "
                                 "e.g. 'cpu' or 'cuda'") from exc
        try:
            self.model = model.to(self.device).eval()
        except (RuntimeError, AssertionError) as exc:  # torch without CUDA asserts
            raise DetectionError(f"open-vocabulary detector: device {device!r} cannot be used ({reason(exc)}); "
                                 "use 'cpu', or a GPU torch can see") from exc
        self.processor = processor
        self.source = source

    @classmethod
    def from_folder(cls, folder: str | Path, device: str | torch.device = "cpu", threshold: float | None = None,
                    template: str | None = None) -> OpenVocabDetector:
        """Load the model and processor that ``save_pretrained`` wrote to ``folder`` (safetensors only, nothing is
        downloaded). ``threshold`` (0..1; OWLv2 0.1, Grounding DINO 0.25 by default) is the score a box needs to
        count as found; ``template`` turns a name into a prompt (``"a photo of a {name}"``)."""
        path = Path(folder).expanduser()
        model_type = read_model_type(path)
        transformers = _transformers()
        if model_type == OWLV2:
            model_cls, processor_cls = transformers.Owlv2ForObjectDetection, transformers.Owlv2Processor
        else:
            model_cls, processor_cls = transformers.AutoModelForZeroShotObjectDetection, transformers.AutoProcessor
        options = {"local_files_only": True}  # a folder, never the hub
        try:
            with _quiet_loading(transformers):
                model = model_cls.from_pretrained(str(path), use_safetensors=True, dtype=torch.float32, **options)
        except Exception as exc:
            raise DetectionError(f"open-vocabulary detector weights {path}: the {model_type} model cannot be loaded "
                                 f"({reason(exc)}); {FETCH_HINT}") from exc
        try:
            processor = processor_cls.from_pretrained(str(path), **options)
        except Exception as exc:
            raise DetectionError(f"open-vocabulary detector weights {path}: the {model_type} processor (image "
                                 f"processor and tokenizer files) cannot be loaded ({reason(exc)}); save the processor "
                                 f"into the folder too (processor.save_pretrained), or {FETCH_HINT}") from exc
        return cls(model, processor, model_type, device=device, threshold=threshold, template=template,
                   source=str(path))

    def __repr__(self) -> str:
        return (f"OpenVocabDetector({self.model_type}, {self.source or 'in memory'}, device={self.device}, "
                f"threshold={self.threshold}, template={self.template!r})")

    def prompts(self, names: Sequence[str]) -> list[str]:
        """The text the model is given for each name."""
        return [self.template.format(name=name.strip()) for name in check_names(names)]

    def detect(self, rgb: np.ndarray, names: Sequence[str]) -> Detections:
        """One box per name in ``rgb`` (H, W, 3) uint8 at any size, in the order asked (module docstring)."""
        names = check_names(names)
        scores, boxes = self.candidates(rgb, names)
        height, width = np.asarray(rgb).shape[:2]
        best_prompt = scores.argmax(axis=1)
        chosen = np.empty(len(names), np.int64)
        for i in range(len(names)):
            found = np.flatnonzero((best_prompt == i) & (scores[:, i] > self.threshold))
            pool = found if len(found) else np.arange(len(scores))
            chosen[i] = pool[np.argmax(scores[pool, i])]
        return Detections(_nonempty(boxes[chosen], width, height), scores[chosen, np.arange(len(names))], names)

    @torch.no_grad()
    def candidates(self, rgb: np.ndarray, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Every box the model predicts, before the choice of one per name: ``scores`` (Q, N), each box's score
        (0..1) for each name's prompt, and ``boxes`` (Q, 4) normalised (u0, v0, u1, v1) to the image's width and
        height, not clipped (a box may reach past the image's edge)."""
        image = check_image(rgb, f"{self.model_type} detector input")
        prompts = self.prompts(names)
        if self.model_type == OWLV2:
            return self._owlv2(image, prompts)
        return self._grounding_dino(image, prompts)

    def _inputs(self, **kwargs: Any) -> dict[str, torch.Tensor]:
        try:
            batch = self.processor(return_tensors="pt", **kwargs)
        except Exception as exc:
            raise DetectionError(f"{self.model_type} detector: the processor cannot prepare the image and prompts "
                                 f"({reason(exc)})") from exc
        return {k: v.to(self.device) for k, v in batch.items()}

    def _owlv2(self, image: np.ndarray, prompts: list[str]) -> tuple[np.ndarray, np.ndarray]:
        inputs = self._inputs(text=[prompts], images=[image], truncation=True)
        out = self.model(**inputs)
        scores = torch.sigmoid(out.logits[0].double()).cpu().numpy()  # (Q, N)
        # OWLv2 pads the image to a square of side max(H, W) (at the bottom and right) and predicts boxes in it
        height, width = image.shape[:2]
        side = max(height, width)
        boxes = _corners(out.pred_boxes[0]) * (np.array([side / width, side / height] * 2))
        return scores, boxes

    def _grounding_dino(self, image: np.ndarray, prompts: list[str]) -> tuple[np.ndarray, np.ndarray]:
        # one lower-case caption, each prompt ending in ". " as Grounding DINO was trained ("drawer unit. can.");
        # a prompt's tokens are those whose characters lie inside it; its score for a box, its best token's
        text, spans = "", []
        for prompt in (p.replace(".", " ").strip().lower() for p in prompts):
            spans.append((len(text), len(text) + len(prompt)))
            text += prompt + ". "
        text = text.strip()
        inputs = self._inputs(images=image, text=text)
        out = self.model(**inputs)
        tokenizer = self.processor.tokenizer
        offsets = tokenizer(text, return_offsets_mapping=True)["offset_mapping"]
        token_scores = torch.sigmoid(out.logits[0].double()).cpu().numpy()  # (Q, max_text_len)
        scores = np.zeros((token_scores.shape[0], len(prompts)))
        for i, (lo, hi) in enumerate(spans):
            tokens = [t for t, (a, b) in enumerate(offsets) if lo <= a < b <= hi and t < token_scores.shape[1]]
            if not tokens:
                raise DetectionError(f"{self.model_type} detector: the prompt {prompts[i]!r} has no token within "
                                     f"the model's {token_scores.shape[1]} text positions; use fewer or shorter names")
            scores[:, i] = token_scores[:, tokens].max(axis=1)
        return scores, _corners(out.pred_boxes[0])  # normalised to the image itself (no square padding)


def _corners(cxcywh: torch.Tensor) -> np.ndarray:
    """(Q, 4) centre, width, height -> (Q, 4) u0, v0, u1, v1 as float64."""
    b = cxcywh.double().cpu().numpy()
    half = b[:, 2:] / 2
    return np.concatenate([b[:, :2] - half, b[:, :2] + half], axis=1)


def _nonempty(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """Boxes clipped to the image and at least a pixel wide and high (a box the model puts partly outside the
    image, or one with no width, still names a place in it)."""
    out = np.clip(np.asarray(boxes, np.float64), 0.0, 1.0)
    for lo, hi, size in ((0, 2, 1.0 / width), (1, 3, 1.0 / height)):
        centre = np.clip((out[:, lo] + out[:, hi]) / 2, size / 2, 1 - size / 2)
        thin = out[:, hi] - out[:, lo] < size
        out[thin, lo], out[thin, hi] = centre[thin] - size / 2, centre[thin] + size / 2
    return out
