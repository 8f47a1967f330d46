"""swim.detection.open_vocab on tiny randomly initialised OWLv2 and Grounding DINO checkpoints written to tmp_path
with save_pretrained (safetensors), read back with from_folder: one box per name, normalised to the input image
(non-square too: OWLv2 pads to a square), boxes equal to transformers' own post-processing, and the errors."""

from __future__ import annotations

import importlib
import json
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import torch

transformers = pytest.importorskip("transformers")

from swim.detection.base import DetectionError, Detector  # noqa: E402
from swim.detection.open_vocab import OpenVocabDetector, read_model_type  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")
NAMES = ("drawer unit", "can")


def image_processor(model: str, name: str, **kwargs):
    """The model's image processor that needs no torchvision: the PIL one (``...Pil`` in transformers >= 5.2x, the
    plain name before)."""
    try:
        module = importlib.import_module(f"transformers.models.{model}.image_processing_pil_{model}")
        cls = getattr(module, name + "Pil")
    except ImportError:
        cls = getattr(transformers, name)
    return cls(**kwargs)


def _byte_chars() -> list[str]:
    """The 256 characters CLIP's byte-level BPE writes bytes as (GPT-2's table)."""
    bs = [*range(ord("!"), ord("~") + 1), *range(ord("¡"), ord("¬") + 1), *range(ord("®"), ord("ÿ") + 1)]
    cs, n = bs[:], 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return [chr(c) for c in cs]


def tiny_clip_tokenizer() -> transformers.CLIPTokenizer:
    """A CLIP tokenizer of single bytes (with and without the end-of-word mark) and no merges: any text encodes.
    16 positions, as OWLv2's own; longer prompts are truncated."""
    chars = _byte_chars()
    vocab = {t: i for i, t in enumerate([*chars, *(c + "</w>" for c in chars), "<|startoftext|>", "<|endoftext|>"])}
    return transformers.CLIPTokenizer(vocab=vocab, merges=[], model_max_length=16)


@pytest.fixture(scope="module")
def owlv2_folder(tmp_path_factory):
    tokenizer = tiny_clip_tokenizer()
    n = len(tokenizer)
    config = transformers.Owlv2Config(
        text_config=dict(vocab_size=n, hidden_size=16, intermediate_size=32, num_hidden_layers=1,
                         num_attention_heads=2, max_position_embeddings=16, bos_token_id=n - 2, eos_token_id=n - 1,
                         pad_token_id=n - 1),
        vision_config=dict(hidden_size=16, intermediate_size=32, num_hidden_layers=1, num_attention_heads=2,
                           image_size=32, patch_size=8),
        projection_dim=16)
    torch.manual_seed(0)
    model = transformers.Owlv2ForObjectDetection(config).eval()
    processor = transformers.Owlv2Processor(image_processor=image_processor("owlv2", "Owlv2ImageProcessor",
                                                                                  size={"height": 32, "width": 32}),
                                            tokenizer=tokenizer)
    folder = tmp_path_factory.mktemp("owlv2")
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    assert (folder / "model.safetensors").is_file() and not list(folder.glob("*.bin"))
    return folder


@pytest.fixture(scope="module")
def owlv2(owlv2_folder):
    return OpenVocabDetector.from_folder(owlv2_folder)


def image(height: int, width: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


@pytest.mark.parametrize("shape", [(48, 64), (64, 48), (40, 40)])
def test_one_box_per_name_in_order_within_the_image(owlv2, shape):
    assert isinstance(owlv2, Detector) and owlv2.input_size == 0 and owlv2.model_type == "owlv2"
    rgb = image(*shape)
    det = owlv2.detect(rgb, NAMES)
    assert det.names == NAMES and det.boxes.shape == (2, 4) and det.scores.shape == (2,)
    b = det.boxes
    assert ((b >= 0) & (b <= 1)).all() and (b[:, 2] > b[:, 0]).all() and (b[:, 3] > b[:, 1]).all()
    assert ((det.scores >= 0) & (det.scores <= 1)).all()
    again = owlv2.detect(rgb.copy(), list(NAMES))
    np.testing.assert_array_equal(again.boxes, det.boxes)
    np.testing.assert_array_equal(again.scores, det.scores)
    one = owlv2.detect(rgb, "can")  # a single name as a string
    assert one.names == ("can",) and one.boxes.shape == (1, 4)


@pytest.mark.parametrize("shape", [(48, 64), (64, 48)])
def test_boxes_are_transformers_post_processing_normalised_to_the_image(owlv2, shape):
    """Every candidate box equals Owlv2Processor's own post-processing at the image's size (which undoes the square
    padding) divided by width and height; each chosen box is the best candidate for its name."""
    rgb = image(*shape, seed=1)
    height, width = shape
    scores, boxes = owlv2.candidates(rgb, NAMES)
    inputs = owlv2.processor(text=[owlv2.prompts(NAMES)], images=[rgb], return_tensors="pt", truncation=True)
    with torch.no_grad():
        out = owlv2.model(**inputs)
    ref = owlv2.processor.post_process_grounded_object_detection(out, threshold=-1.0, target_sizes=[(height, width)])[0]
    np.testing.assert_allclose(boxes, ref["boxes"].double().numpy() / [width, height, width, height], atol=1e-5)
    np.testing.assert_allclose(scores.max(axis=1), ref["scores"].double().numpy(), atol=1e-6)
    det = owlv2.detect(rgb, NAMES)
    for i in range(len(NAMES)):
        q = int(np.argmin(np.abs(scores[:, i] - det.scores[i])))
        np.testing.assert_allclose(det.scores[i], scores[q, i])
        assert np.abs(det.boxes[i] - np.clip(boxes[q], 0, 1)).max() <= 1.0 / min(height, width)


class FixedOutput(torch.nn.Module):
    """A stand-in model whose raw output is given: logits (1, Q, N), pred_boxes (1, Q, 4) centre/size."""

    def __init__(self, logits, pred_boxes):
        super().__init__()
        self.logits, self.pred_boxes = torch.tensor([logits]), torch.tensor([pred_boxes])

    def forward(self, **inputs):
        assert inputs["input_ids"].shape[0] == self.logits.shape[-1]  # one prompt per name
        return SimpleNamespace(logits=self.logits, pred_boxes=self.pred_boxes)


def test_a_predicted_box_maps_to_its_place_in_a_non_square_image(owlv2):
    """A 48x64 (H x W) image is padded to 64x64 at the bottom: the box centred at (0.25, 0.25) of half the padded
    square's side covers pixels x 0..32, y 0..32, so u 0..0.5 and v 0..2/3. Each name gets, of the boxes whose best
    prompt is its own and that pass the threshold, the highest-scoring ("can": box 2, though box 0 scores higher for
    it, box 0 being the drawer's); "cup" is no box's best: the box scoring highest for it anyway, with its score."""
    logits = [[3.0, 2.0, -4.0], [1.0, -5.0, -3.0], [-1.0, 0.5, -2.5]]
    boxes = [[0.25, 0.25, 0.5, 0.5], [0.5, 0.5, 0.2, 0.2], [0.75, 0.3, 0.5, 0.2]]
    det = OpenVocabDetector(FixedOutput(logits, boxes), owlv2.processor, "owlv2", threshold=0.2)
    d = det.detect(image(48, 64), (*NAMES, "cup"))
    box2 = [0.5, 0.2 * 64 / 48, 1.0, 0.4 * 64 / 48]
    np.testing.assert_allclose(d.boxes, [[0.0, 0.0, 0.5, 2 / 3], box2, box2])
    sig = lambda x: 1 / (1 + np.exp(-x))  # noqa: E731
    np.testing.assert_allclose(d.scores, sig(np.array([3.0, 0.5, -2.5])))
    tall = det.detect(image(64, 48), (*NAMES, "cup"))  # padded at the right instead
    np.testing.assert_allclose(tall.boxes[0], [0.0, 0.0, 2 / 3, 0.5])
    # a box reaching past the edge is clipped; one with no width gets a pixel's
    edge = OpenVocabDetector(FixedOutput([[2.0]], [[0.9, 0.5, 0.6, 0.0]]), owlv2.processor, "owlv2")
    np.testing.assert_allclose(edge.detect(image(40, 40), ("can",)).boxes[0], [0.6, 0.5 - 1 / 80, 1.0, 0.5 + 1 / 80])


def test_loads_local_safetensors_only(owlv2_folder, monkeypatch):
    seen = []
    real = transformers.Owlv2ForObjectDetection.from_pretrained.__func__

    def spy(cls, path, *args, **kwargs):
        seen.append(kwargs)
        return real(cls, path, *args, **kwargs)

    monkeypatch.setattr(transformers.Owlv2ForObjectDetection, "from_pretrained", classmethod(spy))
    det = OpenVocabDetector.from_folder(str(owlv2_folder), threshold=0.3, template="an image of {name}")
    assert seen and seen[0]["local_files_only"] is True and seen[0]["use_safetensors"] is True
    assert det.threshold == 0.3 and det.prompts(["can "]) == ["an image of can"]


# ---- errors --------------------------------------------------------------------------------------------------
def test_missing_folder_or_weights_or_another_model(tmp_path, owlv2_folder):
    with pytest.raises(DetectionError, match=r"nowhere.*does not exist.*save_pretrained"):
        OpenVocabDetector.from_folder(tmp_path / "nowhere")
    with pytest.raises(DetectionError, match="no config.json"):
        OpenVocabDetector.from_folder(tmp_path)
    (tmp_path / "config.json").write_text((owlv2_folder / "config.json").read_text())
    with pytest.raises(DetectionError, match="no weights; it needs model.safetensors"):
        OpenVocabDetector.from_folder(tmp_path)
    (tmp_path / "pytorch_model.bin").write_bytes(b"pickle")
    with pytest.raises(DetectionError, match=r"only pickled weights \(pytorch_model.bin\)"):
        OpenVocabDetector.from_folder(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({"model_type": "bert"}))
    with pytest.raises(DetectionError, match="model_type 'bert'.*owlv2, grounding-dino"):
        read_model_type(tmp_path)
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(DetectionError, match="config.json: cannot be read"):
        read_model_type(tmp_path)
    model_only = tmp_path / "model_only"
    model_only.mkdir()
    for name in ("config.json", "model.safetensors"):
        (model_only / name).write_bytes((owlv2_folder / name).read_bytes())
    with pytest.raises(DetectionError, match="processor.*cannot be loaded"):
        OpenVocabDetector.from_folder(model_only)
    for error in (DetectionError, ValueError):
        with pytest.raises(error):
            OpenVocabDetector.from_folder(tmp_path / "nowhere")


def test_truncated_weights_are_refused_naming_the_folder(owlv2_folder, tmp_path):
    import shutil

    folder = shutil.copytree(owlv2_folder, tmp_path / "owl")
    weights = folder / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    with pytest.raises(DetectionError, match=r"owl: the owlv2 model cannot be loaded \(.*\); save a checkpoint") as info:
        OpenVocabDetector.from_folder(folder)
    assert "\n" not in str(info.value)


def test_without_transformers_the_error_names_the_extra(owlv2_folder, monkeypatch):
    monkeypatch.setitem(sys.modules, "transformers", None)
    with pytest.raises(DetectionError, match=r"pip install 'swim\[detect\]'"):
        OpenVocabDetector.from_folder(owlv2_folder)


def test_bad_images_names_and_settings(owlv2):
    rgb = image(48, 64)
    with pytest.raises(DetectionError, match="expected uint8"):
        owlv2.detect(rgb.astype(np.float32) / 255, NAMES)
    nan = rgb.astype(np.float32)
    nan[0, 0, 0] = np.nan
    with pytest.raises(DetectionError, match="NaN"):
        owlv2.detect(nan, NAMES)
    with pytest.raises(DetectionError, match="shape"):
        owlv2.detect(rgb[..., 0], NAMES)
    for names in ((), ("",), ["can", "  "]):
        with pytest.raises(DetectionError, match="non-empty names"):
            owlv2.detect(rgb, names)
    with pytest.raises(DetectionError, match="threshold"):
        OpenVocabDetector(owlv2.model, owlv2.processor, "owlv2", threshold=1.5)
    with pytest.raises(DetectionError, match="no '{name}'"):
        OpenVocabDetector(owlv2.model, owlv2.processor, "owlv2", template="a photo")
    with pytest.raises(DetectionError, match="device"):
        OpenVocabDetector(owlv2.model, owlv2.processor, "owlv2", device="gpu0")
    if not torch.cuda.is_available():
        with pytest.raises(DetectionError, match="device 'cuda' cannot be used"):
            OpenVocabDetector(torch.nn.Linear(1, 1), owlv2.processor, "owlv2", device="cuda")


# ---- Grounding DINO ------------------------------------------------------------------------------------------
def tiny_bert_tokenizer() -> transformers.BertTokenizer:
    """A word-piece vocabulary with BERT's ids for [CLS] 101, [SEP] 102, '.' 1012 and '?' 1029, which Grounding
    DINO's text masks look for."""
    vocab = {f"[unused{i}]": i for i in range(1030)}
    vocab = {("[PAD]" if i == 0 else t): i for t, i in vocab.items()}
    fixed = {100: "[UNK]", 101: "[CLS]", 102: "[SEP]", 103: "[MASK]", 1012: ".", 1029: "?"}
    words = ["a", "photo", "of", "drawer", "unit", "can", *"bcdefghijklmnopqrstuvwxyz",
             *("##" + c for c in "abcdefghijklmnopqrstuvwxyz")]
    tokens = [f"[unused{i}]" for i in range(1030)]
    for i, t in fixed.items():
        tokens[i] = t
    for i, w in enumerate(words, start=104):
        tokens[i] = w
    tokens[0] = "[PAD]"
    return transformers.BertTokenizer(vocab={t: i for i, t in enumerate(tokens)})


@pytest.fixture(scope="module")
def grounding_dino(tmp_path_factory):
    tokenizer = tiny_bert_tokenizer()
    config = transformers.GroundingDinoConfig(
        backbone_config=transformers.SwinConfig(image_size=32, patch_size=4, embed_dim=8, depths=[1, 1, 1, 1],
                                                num_heads=[1, 1, 1, 1], window_size=4, out_indices=[2, 3, 4],
                                                out_features=["stage2", "stage3", "stage4"]),
        text_config=transformers.BertConfig(vocab_size=len(tokenizer), hidden_size=32, num_hidden_layers=1,
                                            num_attention_heads=2, intermediate_size=32, max_position_embeddings=64),
        d_model=32, encoder_layers=1, decoder_layers=2, encoder_ffn_dim=32, decoder_ffn_dim=32,
        encoder_attention_heads=2, decoder_attention_heads=2, num_queries=10, num_feature_levels=3,
        encoder_n_points=2, decoder_n_points=2, max_text_len=32, disable_custom_kernels=True)
    torch.manual_seed(0)
    model = transformers.GroundingDinoForObjectDetection(config).eval()
    processor = transformers.GroundingDinoProcessor(
        image_processor=image_processor("grounding_dino", "GroundingDinoImageProcessor",
                                        size={"shortest_edge": 64, "longest_edge": 128}),
        tokenizer=tokenizer)
    folder = tmp_path_factory.mktemp("grounding_dino")
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return OpenVocabDetector.from_folder(folder)


def test_grounding_dino_one_box_per_name_as_transformers_places_it(grounding_dino):
    det = grounding_dino
    assert det.model_type == "grounding-dino" and det.template == "{name}" and det.threshold == 0.25
    rgb = image(48, 64, seed=2)
    d = det.detect(rgb, NAMES)
    assert d.names == NAMES and d.boxes.shape == (2, 4)
    assert (d.boxes[:, 2] > d.boxes[:, 0]).all() and (d.boxes[:, 3] > d.boxes[:, 1]).all()
    np.testing.assert_array_equal(det.detect(rgb, NAMES).boxes, d.boxes)
    scores, boxes = det.candidates(rgb, NAMES)
    inputs = det.processor(images=rgb, text="drawer unit. can.", return_tensors="pt")
    with torch.no_grad():
        out = det.model(**inputs)
    ref = det.processor.post_process_grounded_object_detection(out, inputs.input_ids, threshold=-1.0,
                                                               text_threshold=0.0, target_sizes=[(48, 64)])[0]
    np.testing.assert_allclose(boxes, ref["boxes"].double().numpy() / [64, 48, 64, 48], atol=1e-5)
    # tokens [CLS] drawer unit . can . [SEP]: "drawer unit" scores by its best of tokens 1-2, "can" by token 4
    probs = torch.sigmoid(out.logits[0].double()).numpy()
    np.testing.assert_allclose(scores, np.stack([probs[:, 1:3].max(axis=1), probs[:, 4]], axis=1))


def test_open_vocab_collection_on_the_fake_robot_with_replayed_frames(owlv2_folder, tmp_path, capsys):
    """`swim collect --robot fake --camera replay` with G's crop from OWLv2 (region open_vocab): the detector sees the
    replayed frame, its box is G's crop, the episodes are recorded; without --detector the command says what to add."""
    from swim.affordance import AffordanceConfig, AffordanceModel
    from swim.cli.main import main
    from swim.data.episodes import EpisodeDataset
    from swim.training import checkpoint

    assert main(["robot", "frames", "--task", "drawer", "--seed", "3", "--out", str(tmp_path / "frames")]) == 0
    cfg = AffordanceConfig.preset("debug")
    checkpoint.save(tmp_path / "G", config=cfg, model=AffordanceModel(cfg.model))
    base = ["collect", "--robot", "fake", "--camera", "replay", "--frames", str(tmp_path / "frames"), "--task", "drawer",
            "--policy", "affordance", "--affordance", str(tmp_path / "G"), "--policy-arg", "region=open_vocab", "--json"]
    capsys.readouterr()
    assert main(base + ["--episodes", "1", "--out", str(tmp_path / "none")]) == 2
    assert "needs --detector DIR" in capsys.readouterr().err
    base += ["--detector", str(owlv2_folder)]
    assert main(base + ["--dry-run", str(tmp_path / "plan.png")]) == 0
    assert (tmp_path / "plan.png").stat().st_size > 1000
    capsys.readouterr()
    assert main(base + ["--episodes", "2", "--out", str(tmp_path / "rd")]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 2
    assert [e.info["hardware"] for e in EpisodeDataset(tmp_path / "rd")] == ["fake", "fake"]
