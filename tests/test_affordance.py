"""The affordance model G: shapes, losses, augmentation, training, checkpoints, resume, proposals, bad data."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from swim import actions
from swim.config import ConfigError
from swim.affordance import AffordanceConfig, AffordanceModel, load, predict, propose
from swim.affordance.data import ClipSamples, augment, resample_waypoints
from swim.affordance.losses import chamfer, heatmap_kl, losses
from swim.affordance.model import spatial_softmax
from swim.synthetic.handles import toy_clip, write_toy_clips
from swim.affordance.train import train
from swim.training.contract import TrainingError
from swim.data.npz import DataFormatError, write_record
from swim.training import checkpoint

DEBUG = AffordanceConfig.preset("debug")


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    root = tmp_path_factory.mktemp("clips")
    write_toy_clips(root, 16, size=32, seed=5)
    return root


def _model(seed: int = 0) -> AffordanceModel:
    torch.manual_seed(seed)
    return AffordanceModel(DEBUG.model)


def test_shapes_and_ranges() -> None:
    m, c = _model().eval(), DEBUG.model
    x = torch.rand(3, 3, c.image_size, c.image_size)
    enc, traj = m(x)
    h = c.image_size // 2
    assert enc.log_heatmaps.shape == (3, c.num_keypoints, h, h)
    assert torch.allclose(enc.log_heatmaps.exp().sum(dim=(2, 3)), torch.ones(3, c.num_keypoints), atol=1e-5)
    assert enc.keypoints.shape == (3, c.num_keypoints, 2) and ((enc.keypoints > 0) & (enc.keypoints < 1)).all()
    assert torch.allclose(enc.log_weights.exp().sum(-1), torch.ones(3), atol=1e-5)
    assert traj.shape == (3, c.num_waypoints, 2)
    # five grasps on image 1 share its encoding and match per-image calls
    grasps = torch.rand(5, 2)
    many = m.trajectory(enc.memory, grasps, torch.ones(5, dtype=torch.long))
    one = m.trajectory(enc.memory[1:2].expand(5, -1, -1), grasps)
    assert torch.allclose(many, one, atol=1e-6)
    with pytest.raises(ValueError, match=r"expected \(B, 3, 32, 32\)"):
        m.encode(torch.rand(1, 3, 40, 40))


def test_spatial_softmax_finds_the_peak() -> None:
    logits = torch.full((1, 2, 8, 16), -50.0)
    logits[0, 0, 2, 5] = 50.0  # row 2, col 5
    logits[0, 1, 7, 0] = 50.0
    _, kp = spatial_softmax(logits)
    assert torch.allclose(kp[0], torch.tensor([[5.5 / 16, 2.5 / 8], [0.5 / 16, 7.5 / 8]]), atol=1e-5)


def test_loss_terms() -> None:
    contacts = torch.tensor([[[0.2, 0.3], [0.6, 0.6], [9.0, 9.0]]])
    mask = torch.tensor([[True, True, False]])
    assert chamfer(contacts[:, :2].clone(), contacts, mask).item() == pytest.approx(0.0, abs=1e-6)
    off = chamfer(torch.tensor([[[0.2, 0.3]]]), contacts, mask).item()  # the second contact is 0.5 from it
    assert off == pytest.approx(0.5 * (0.0 + 0.5 * 0.5), abs=1e-5)
    m = _model().eval()
    enc, traj = m(torch.rand(1, 3, 32, 32))
    kl = heatmap_kl(enc, contacts, mask, 0.05)
    assert kl.item() > 0
    terms = losses(enc, traj, {"contacts": contacts, "contact_mask": mask, "trajectory": traj.detach() + 0.1}, DEBUG.train)
    assert set(terms) == {"keypoint", "heatmap", "trajectory", "total"}
    assert terms["trajectory"].item() == pytest.approx(0.1, abs=1e-5)
    t = DEBUG.train
    want = t.scale_keypoint * terms["keypoint"] + t.scale_heatmap * terms["heatmap"] + t.scale_trajectory * terms["trajectory"]
    assert terms["total"].item() == pytest.approx(want.item(), rel=1e-6)


def test_resample_waypoints() -> None:
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], np.float32)
    assert np.allclose(resample_waypoints(pts, 5), [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1]])
    assert np.allclose(resample_waypoints(pts, 1), [[1, 1]])
    assert np.allclose(resample_waypoints(pts[:1], 3), [[0, 0]] * 3)


def test_augmentation_moves_labels_with_pixels() -> None:
    img = np.zeros((40, 48, 3), np.uint8)
    contact, way = (31, 17), (5, 30)  # (col, row)
    img[contact[1], contact[0]] = (255, 255, 255)
    img[way[1], way[0]] = (0, 0, 255)
    c = np.array([[(contact[0] + 0.5) / 48, (contact[1] + 0.5) / 40]], np.float32)
    w = np.array([[(way[0] + 0.5) / 48, (way[1] + 0.5) / 40]], np.float32)
    cfg = DEBUG.with_overrides({"train.jitter": "0", "train.crop_scale": "0.5"})
    flips = 0
    for seed in range(20):
        out, c2, w2 = augment(img, c, w, np.random.default_rng(seed), cfg)
        H, W = out.shape[:2]
        col, row = int(c2[0, 0] * W), int(c2[0, 1] * H)
        assert 0 <= c2.min() and c2.max() <= 1, "contacts must stay inside the crop"
        assert tuple(out[row, col]) == (255, 255, 255)
        if 0 <= w2[0, 0] < 1 and 0 <= w2[0, 1] < 1:
            assert tuple(out[int(w2[0, 1] * H), int(w2[0, 0] * W)]) == (0, 0, 255)
        flips += c2[0, 0] < 0.5
    assert 0 < flips < 20


def test_a_few_steps_lower_the_loss(clips) -> None:
    data = ClipSamples(clips, DEBUG)
    batch = torch.utils.data.default_collate([data[(i, -1)] for i in range(6)])
    m = _model()
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    history = []
    for _ in range(20):
        enc, traj = m(batch["image"], batch["grasp"])
        terms = losses(enc, traj, batch, DEBUG.train)
        opt.zero_grad()
        terms["total"].backward()
        opt.step()
        history.append({k: v.item() for k, v in terms.items()})
    assert history[-1]["total"] < 0.6 * history[0]["total"]
    assert history[-1]["keypoint"] < history[0]["keypoint"]


def _weights(path) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    return load_file(str(path / "checkpoint" / "model.safetensors"))


def test_train_resume_is_bitwise_and_load_roundtrips(clips, tmp_path) -> None:
    cfg = DEBUG.with_overrides({"train.steps": "8", "train.checkpoint_every": "4", "train.log_every": "2", "train.batch_size": "4"})
    result = train(cfg, clips, tmp_path / "a", log=lambda s: None)
    assert result.precision["requested"] == "float32" and result.precision["resolved"] == "float32"
    assert "train/loss/total" in result.metrics and result.step == 8
    train(cfg, clips, tmp_path / "b", stop_after=6, log=lambda s: None)  # killed after step 6, between checkpoints
    assert checkpoint.load(tmp_path / "b" / "checkpoint", _model()).step == 4
    train(cfg, clips, tmp_path / "b", log=lambda s: None)
    wa, wb = _weights(tmp_path / "a"), _weights(tmp_path / "b")
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    la = (tmp_path / "a" / "metrics.jsonl").read_text().splitlines()
    lb = (tmp_path / "b" / "metrics.jsonl").read_text().splitlines()
    strip = lambda ls: [{k: v for k, v in json.loads(x).items() if k != "train/clips_per_s"} for x in ls]  # noqa: E731
    assert strip(la) == strip(lb) and len(la) == 4
    # load(dir) gives a model whose weights and outputs equal the saved ones, bit for bit
    model, config = load(tmp_path / "a")
    assert config == cfg
    assert all(torch.equal(v, wa[k]) for k, v in model.state_dict().items() if k in wa)
    again, _ = load(tmp_path / "a" / "checkpoint")
    x = torch.rand(2, 3, 32, 32)
    with torch.no_grad():
        assert torch.equal(model(x)[1], again(x)[1])
    with pytest.raises(TrainingError, match=r"other settings \(differs in train\.lr\)"):
        train(cfg.with_overrides({"train.lr": "0.5"}), clips, tmp_path / "a", log=lambda s: None)


def _scene(size: int = 32):
    clip = toy_clip(np.random.default_rng(3), "scene", size)
    rgb = clip.frames[0]
    cols = (np.arange(size) + 0.5) / size
    depth = np.tile(0.5 + cols, (size, 1)).astype(np.float32)  # depth encodes the column
    return rgb, depth


@pytest.mark.parametrize("spec", [actions.FRANKA, actions.STRETCH])
def test_proposals_are_valid_hybrid_actions(spec) -> None:
    rgb, depth = _scene()
    m = _model().eval()
    cfg = DEBUG.sample.with_overrides({"waypoints": "2", "depth_window": "0"})
    acts = propose(m, rgb, depth, spec, 200, np.random.default_rng(0), config=cfg, greedy_first=True)
    assert acts.shape == (200, 3, 9) and acts.dtype == np.float32 and np.isfinite(acts).all()
    actions.validate(acts, spec)
    assert (acts[..., 0] == 0).all()
    pix = acts[..., 3:5]
    assert (pix >= 0).all() and (pix < 1).all()
    cols = np.floor(acts[:, 0, 3] * 32)
    assert np.allclose(acts[:, 0, 5], 0.5 + (cols + 0.5) / 32 + spec.grasp_depth_offset, atol=1e-5), \
        "grasp depth is read from the depth image at the pixel, plus the robot's grasp offset behind the surface"
    assert (acts[:, 1:, 5] - acts[:, :1, 5]).mean() < -0.02, "post-grasp depth is biased towards the camera"
    assert (np.diff(acts[..., 5], axis=1) <= 1e-6).all(), "post-grasp depths follow a path that keeps pulling"
    assert np.unique(acts[:, 0, 3:5], axis=0).shape[0] > 100, "proposals are stochastic"
    if spec is actions.STRETCH:
        assert (acts[..., 2] == 0).all()
    # the top proposal is G's best keypoint, and repeats with the same seed
    pred = predict(m, rgb)
    assert np.allclose(acts[0, 0, 3:5], pred.keypoints[np.argmax(pred.weights)], atol=1e-6)
    again = propose(m, rgb, depth, spec, 200, np.random.default_rng(0), config=cfg, greedy_first=True)
    assert np.array_equal(acts, again)
    # the fast path (trajectories per keypoint, shifted by the grasp noise) equals the per-proposal head on the
    # top proposal, which has no noise
    exact = propose(m, rgb, depth, spec, 200, np.random.default_rng(0), config=cfg.with_overrides({"trajectory_per_proposal": "true"}), greedy_first=True)
    assert np.allclose(exact[0], acts[0], atol=1e-5) and np.array_equal(exact[:, 0], acts[:, 0])


def test_reused_passes_give_the_same_proposals_from_one_encoder_pass(monkeypatch) -> None:
    from swim.affordance.sample import reused_passes

    rgb, depth = _scene()
    m = _model().eval()
    cfg = DEBUG.sample.with_overrides({"waypoints": "2"})
    draws = [(2, (0.0, 0.0, 1.0, 1.0)), (0, (0.0, 0.0, 1.0, 1.0)), (2, (0.25, 0.5, 0.75, 1.0))]

    def proposals():
        return [propose(m, rgb, depth, actions.FRANKA, 50, np.random.default_rng(i), box=box,
                        config=cfg.with_overrides({"waypoints": str(k)})) for i, (k, box) in enumerate(draws)]

    alone = proposals()
    calls = []
    encode = m.encode
    monkeypatch.setattr(m, "encode", lambda x: calls.append(1) or encode(x))
    with reused_passes():
        shared = proposals()
    assert len(calls) == 2  # one pass per (image, crop), not one per draw
    assert all(np.array_equal(a, b) for a, b in zip(alone, shared))
    proposals()  # outside the block every draw runs G again
    assert len(calls) == 5


def test_depth_at_reads_the_pixel_not_the_surface_behind_a_thin_bar() -> None:
    from swim.affordance.sample import depth_at

    depth = np.full((9, 9), 1.0, np.float32)
    depth[:, 4] = 0.6  # a one-pixel-wide bar in front of a wall
    depth[2, 2] = 0.0  # a hole
    px = np.array([[4.5 / 9, 4.5 / 9], [2.5 / 9, 2.5 / 9]])
    got = depth_at(depth, px, window=2)
    assert got[0] == pytest.approx(0.6)  # a 5x5 median would have given the wall's 1.0
    assert got[1] == pytest.approx(1.0)  # the hole takes its nearest valid neighbour
    with pytest.raises(ValueError, match="no valid depth"):
        depth_at(np.zeros((9, 9), np.float32), px, window=1)


def test_proposals_in_a_crop_box_and_bf16() -> None:
    rgb, depth = _scene()
    m = _model().eval()
    box = (0.25, 0.5, 0.75, 1.0)
    acts = propose(m, rgb, depth, actions.FRANKA, 100, np.random.default_rng(1), box=box)
    pix = acts[..., 3:5]
    assert (pix[..., 0] >= 0.25).all() and (pix[..., 0] <= 0.75).all() and (pix[..., 1] >= 0.5).all()
    full = propose(m, rgb, depth, actions.FRANKA, 100, np.random.default_rng(1), precision="fp32")
    half = propose(m, rgb, depth, actions.FRANKA, 100, np.random.default_rng(1), precision="bf16")
    actions.validate(half, actions.FRANKA)
    assert np.abs(full[..., 3:5] - half[..., 3:5]).max() < 0.1


def test_bad_inputs_give_clear_errors(tmp_path) -> None:
    rgb, depth = _scene()
    m = _model().eval()
    holes = depth.copy()
    holes[:] = np.nan
    with pytest.raises(ValueError, match="no valid depth"):
        propose(m, rgb, holes, actions.FRANKA, 4, np.random.default_rng(0))
    with pytest.raises(ValueError, match="does not match rgb"):
        propose(m, rgb, depth[:10], actions.FRANKA, 4, np.random.default_rng(0))
    nan_rgb = rgb.astype(np.float32) / 255
    nan_rgb[3, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        predict(m, nan_rgb)
    with pytest.raises(ValueError, match="crop box"):
        propose(m, rgb, depth, actions.FRANKA, 4, np.random.default_rng(0), box=(0.5, 0.5, 0.2, 0.9))
    # an empty clip directory and a clip with NaN labels
    from swim.data.clips import ClipWriter

    ClipWriter(tmp_path / "empty")
    with pytest.raises(DataFormatError, match="no affordance clips"):
        ClipSamples(tmp_path / "empty", DEBUG)
    with pytest.raises(DataFormatError):
        ClipSamples(tmp_path / "missing", DEBUG)
    writer = ClipWriter(tmp_path / "bad")
    clip = toy_clip(np.random.default_rng(0), "bad", 32)
    arrays = {k: getattr(clip, k) for k in ("frames", "contact_points", "trajectory", "action_pixels", "keyframe_index")}
    arrays["contact_points"] = arrays["contact_points"].copy()
    arrays["contact_points"][0, 0] = np.nan
    write_record(writer.path("bad"), arrays, {"clip_id": "bad"})
    data = ClipSamples(tmp_path / "bad", DEBUG)
    with pytest.raises(DataFormatError, match="contact_points.*NaN"):
        data[(0, -1)]


def test_encoder_loads_torchvision_layout_weights(tmp_path) -> None:
    from swim.nn.resnet import resnet18

    torch.manual_seed(11)
    src = resnet18(widths=DEBUG.model.widths)
    path = tmp_path / "r3m_like.pt"
    torch.save({"module.convnet." + k: v for k, v in src.state_dict().items()}, path)
    cfg = DEBUG.model.with_overrides({"pretrained": str(path)})
    m = AffordanceModel(cfg)
    enc_state = m.encoder.state_dict()
    assert all(torch.equal(enc_state[k], v) for k, v in src.state_dict().items() if not k.startswith("fc."))
    with pytest.raises(ValueError, match="do not fit"):
        AffordanceModel(DEBUG.model.with_overrides({"widths": "16,16,32,32", "pretrained": str(path)}))


def test_probe_pieces_crop_and_random_baseline() -> None:
    from swim.affordance.probe import crop_box, random_proposal
    from swim.camera import Extrinsics, Intrinsics, project
    from swim.sim.env import SwimEnv

    env = SwimEnv("drawer")
    try:
        obs, info = env.reset(seed=3)
    finally:
        env.close()
    target = info["privileged"]["target_pos"]
    box = crop_box(obs, target, 0.3)
    uv, _ = project(target, Intrinsics.from_array(obs["intrinsics"]), Extrinsics(obs["extrinsics"]))
    assert box[2] - box[0] == pytest.approx(0.3) and box[0] <= uv[0] <= box[2] and box[1] <= uv[1] <= box[3]
    rng = np.random.default_rng(0)
    for _ in range(20):
        plan = random_proposal(obs, env.robot_spec, box, DEBUG, rng)
        actions.validate(plan, env.robot_spec)
        assert plan.shape == (1 + DEBUG.sample.waypoints, 9)
        assert (plan[:, 3] >= box[0]).all() and (plan[:, 3] <= box[2]).all()


def test_clip_fraction_trains_on_the_first_clips_only(clips, tmp_path) -> None:
    """A third of 16 clips is the first 6 (ceil): the samples are those clips' own, and a G trained on them equals a G
    trained on a folder holding only those 6."""
    third = DEBUG.with_overrides({"train.clip_fraction": "0.34", "train.steps": "4"})
    data = ClipSamples(clips, third)
    assert len(data) == 6 and data.clips.paths == ClipSamples(clips, DEBUG).clips.paths[:6]
    alone = tmp_path / "six"
    for path in data.clips.paths:
        (alone / path.parent.name).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, alone / path.parent.name / path.name)
    shutil.copy(clips / "format.json", alone / "format.json")
    a = train(third, clips, tmp_path / "a", log=lambda s: None)
    b = train(DEBUG.with_overrides({"train.steps": "4"}), alone, tmp_path / "b", log=lambda s: None)
    assert a.metrics["train/clips"] == 6.0
    wa, wb = _weights(tmp_path / "a"), _weights(tmp_path / "b")
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    with pytest.raises(ConfigError, match="clip_fraction"):
        DEBUG.with_overrides({"train.clip_fraction": "0"})
