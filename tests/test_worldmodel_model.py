"""W's model: shapes, imagine == the prior, masking, inputs untouched, bad input errors, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swim import actions as A

from swim.worldmodel.config import TrainConfig, WorldModelConfig
from swim.worldmodel.model import WorldModel, WorldModelInputError
from swim.worldmodel.rssm import RSSMState
from swim.synthetic.squares import render

TRAIN = TrainConfig.preset("debug")


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def make(**over: str) -> WorldModel:
    torch.manual_seed(0)
    return WorldModel(WorldModelConfig.preset("debug").with_overrides(over))


def batch(B: int = 3, T: int = 4, S: int = 16, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    mask = torch.ones(B, T, dtype=torch.bool)
    mask[1, 2:] = False  # a 2-frame clip beside longer sequences
    return {
        "images": torch.randint(0, 256, (B, T, 3, S, S), dtype=torch.uint8, generator=g),
        "actions": torch.rand(B, T - 1, 9, generator=g),
        "mask": mask,
        "reward": torch.rand(B, T, generator=g),
        "reward_mask": torch.rand(B, T, generator=g) > 0.3,
        "goal": torch.randint(0, 256, (B, 3, S, S), dtype=torch.uint8, generator=g),
    }


@pytest.mark.parametrize("over", [{}, {"encoder": "nvae"}, {"stoch_kind": "discrete", "classes": "4"}, {"action_fourier": "3"}])
def test_shapes(over: dict[str, str]) -> None:
    m = make(**over)
    F = m.cfg.feature_size
    b = batch()
    states = m.observe(b["images"], b["actions"], b["mask"])
    assert states.shape == (3, 4) and states.feature.shape == (3, 4, F)
    start = states.last(b["mask"])
    assert start.shape == (3,)
    torch.testing.assert_close(start.deter[1], states.deter[1, 1])  # the last valid frame of the short one
    feats = m.imagine(start[0], torch.rand(7, 5, 9))
    assert feats.shape == (7, 5, F) and feats.dtype == torch.float32
    goal = m.features(b["images"][:1, 0])[0]
    assert m.reward(feats, goal).shape == (7, 5)
    assert m.features(b["images"][:, 0]).shape == (3, F)
    # channels-last frames (as environments give them) are the same images
    torch.testing.assert_close(m.features(b["images"][:, 0].movedim(1, -1)), m.features(b["images"][:, 0]))
    one = m.observe(b["images"][:1], b["actions"][:1])  # (1, T): imagine starts from its last frame
    acts = torch.rand(2, 3, 9)
    assert torch.equal(m.imagine(one, acts, precision="float32"), m.imagine(one[0, -1], acts, precision="float32"))
    assert m.decode(feats).shape == (7, 5, 3, 16, 16)
    loss, metrics = m(b, m.rssm.draw_noise((3, 4)), TRAIN)
    assert loss.ndim == 0 and {"loss/image", "loss/kl", "loss/reward", "loss/total"} <= set(metrics)


def test_action_fourier_features_of_grasp_pixels_only() -> None:
    m = make(action_fourier="4")
    a = torch.zeros(3, 9)
    a[0, 3:6] = torch.tensor([0.30, 0.5, 0.7])  # a grasp
    a[1, 3:6] = torch.tensor([0.30 + 1 / 64, 0.5, 0.7])  # one pixel of a 64 x 64 image beside it
    a[2, 0], a[2, 6] = 1.0, 0.02  # a Cartesian step
    x = m.normalise_actions(a)
    assert x.shape == (3, 9 + 16) and m.cfg.action_features == 25
    torch.testing.assert_close(x[:, :9], make().normalise_actions(a))  # the 9 entries as before
    assert torch.all(x[2, 9:] == 0)  # no pixel, no Fourier features
    assert (x[0, 9:] - x[1, 9:]).abs().max() > 5 * (x[0, 3] - x[1, 3]).abs()  # a pixel apart is far apart
    with torch.no_grad():  # and the imagination runs on them (prior steps == the fast path)
        start = m.rssm.initial(())
        seqs = a[None, :2].expand(4, 2, 9).clone()
        proj = m.rssm.in_action(m.normalise_actions(seqs))
        state = start.map(lambda t: t[None].expand(4, -1))
        ref = []
        for t in range(2):
            state = m.rssm.prior_step(state, proj[:, t])
            ref.append(state.feature)
    torch.testing.assert_close(m.imagine(start, seqs, precision="float32"), torch.stack(ref, 1), atol=1e-5, rtol=1e-5)


def test_paper_feature_is_650() -> None:
    cfg = WorldModelConfig.preset("paper")
    assert (cfg.deter, cfg.stoch, cfg.feature_size, cfg.image_size, cfg.encoder) == (600, 50, 650, 128, "nvae")


def test_imagine_float32_equals_prior_steps() -> None:
    m = make()
    b = batch()
    start = m.observe(b["images"], b["actions"], b["mask"])[0, -1]
    acts = torch.rand(5, 6, 9)
    feats = m.imagine(start, acts, precision="float32")
    with torch.no_grad():
        state = start.map(lambda x: x[None].expand(5, -1))
        proj = m.rssm.in_action(m.normalise_actions(acts))
        ref = []
        for t in range(6):
            state = m.rssm.prior_step(state, proj[:, t])
            ref.append(state.feature)
    torch.testing.assert_close(feats, torch.stack(ref, 1), atol=1e-5, rtol=1e-5)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert not torch.equal(m.imagine(start, acts), feats)  # follows the caller's autocast
    assert torch.equal(m.imagine(start, acts), feats)  # float32 by default
    bf16 = m.imagine(start, acts, precision="bfloat16")
    assert (bf16 - feats).abs().max() < 0.1  # bf16 is close, not equal
    assert not torch.equal(bf16, feats)


def test_imagine_sampling_is_seeded() -> None:
    m = make()
    start = m.rssm.initial(())
    acts = torch.rand(4, 3, 9)
    a = m.imagine(start, acts, sample=True, generator=torch.Generator().manual_seed(1), precision="float32")
    b = m.imagine(start, acts, sample=True, generator=torch.Generator().manual_seed(1), precision="float32")
    c = m.imagine(start, acts, precision="float32")
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_padded_steps_change_nothing() -> None:
    m = make()
    b = batch()
    noise = m.rssm.draw_noise((3, 4), torch.Generator().manual_seed(0))
    loss1, _ = m(b, noise, TRAIN)
    grads1 = torch.autograd.grad(loss1, list(m.parameters()), allow_unused=True)
    b2 = {k: v.clone() for k, v in b.items()}
    b2["images"][1, 2:] = 255 - b2["images"][1, 2:]
    b2["actions"][1, 1:] = 123.0
    b2["reward"][1, 2:] = -50.0
    b2["reward_mask"][1, 2:] = True
    noise2 = noise.clone()
    noise2[1, 2:] = 7.0
    loss2, _ = m(b2, noise2, TRAIN)
    grads2 = torch.autograd.grad(loss2, list(m.parameters()), allow_unused=True)
    assert torch.equal(loss1, loss2)
    for g1, g2 in zip(grads1, grads2):
        assert (g1 is None and g2 is None) or torch.equal(g1, g2)
    # while a valid frame does change the loss
    b2["images"][1, 1] = 255 - b2["images"][1, 1]
    assert not torch.equal(m(b2, noise2, TRAIN)[0], loss1)


def test_reward_trained_only_where_given() -> None:
    m = make()
    b = batch()
    noise = m.rssm.draw_noise((3, 4))
    without = {k: v for k, v in b.items() if k not in ("reward", "reward_mask")}
    _, met = m(without, noise, TRAIN)
    assert met["loss/reward"] == 0
    none_given = dict(b, reward_mask=torch.zeros(3, 4, dtype=torch.bool))
    loss, met = m(none_given, noise, TRAIN)
    grads = torch.autograd.grad(loss, list(m.reward_head.parameters()))
    assert all(torch.count_nonzero(g) == 0 for g in grads)
    loss, met = m(b, noise, TRAIN)
    assert met["loss/reward"] > 0


def test_never_mutates_inputs() -> None:
    m = make()
    b = batch()
    copy = {k: v.clone() for k, v in b.items()}
    noise = m.rssm.draw_noise((3, 4))
    noise_copy = noise.clone()
    loss, _ = m(b, noise, TRAIN)
    loss.backward()
    states = m.observe(b["images"], b["actions"], b["mask"])
    start = states[0, -1]
    start_copy = start.map(torch.clone)
    acts = torch.rand(4, 3, 9)
    acts_copy = acts.clone()
    feats = m.imagine(start, acts)
    feats_copy = feats.clone()
    goal = feats[0, 0].clone()
    m.reward(feats, goal)
    assert torch.equal(goal, feats_copy[0, 0])
    m.decode(feats)
    floats = b["images"].float() / 255
    floats_copy = floats.clone()
    m.features(floats[:, 0])
    for k in b:
        assert torch.equal(b[k], copy[k]), k
    assert torch.equal(noise, noise_copy) and torch.equal(acts, acts_copy) and torch.equal(feats, feats_copy)
    assert torch.equal(floats, floats_copy)
    assert all(torch.equal(x, y) for x, y in zip(start, start_copy))


def test_bad_inputs_give_clear_errors() -> None:
    m = make()
    b = batch()
    imgs = b["images"].float() / 255
    imgs[0, 1, 0, 3, 3] = float("nan")
    with pytest.raises(WorldModelInputError, match="NaN"):
        m.observe(imgs, b["actions"], b["mask"])
    with pytest.raises(WorldModelInputError, match=r"expected \(\.\.\., 3, 16, 16\).*resize"):
        m.features(torch.zeros(2, 3, 32, 32))
    with pytest.raises(WorldModelInputError, match=r"or \(\.\.\., 16, 16, 3\)"):
        m.features(torch.zeros(2, 16, 3, 16))
    with pytest.raises(WorldModelInputError, match="actions"):
        m.observe(b["images"], b["actions"][:, :2], b["mask"])
    with pytest.raises(WorldModelInputError, match="padding must come at the end"):
        m.observe(b["images"], b["actions"], torch.tensor([[True, False, True, True]] * 3))
    bad_actions = b["actions"].clone()
    bad_actions[0, 0, 5] = float("inf")
    with pytest.raises(WorldModelInputError, match="NaN or inf"):
        m.observe(b["images"], bad_actions, b["mask"])
    with pytest.raises(WorldModelInputError, match="one start state"):
        m.imagine(m.rssm.initial((3,)), torch.rand(2, 2, 9))


@pytest.mark.parametrize("precision", ["float32", "bfloat16"])
def test_a_few_steps_lower_the_loss(precision: str) -> None:
    m = make()
    train = TRAIN.with_overrides({"precision": precision})
    opt = torch.optim.Adam(m.parameters(), lr=3e-3, eps=1e-5)
    b = batch(B=2)
    rng = np.random.default_rng(0)
    frames = [[render(rng.uniform(0.2, 0.8, 2), 0.8, 16, np.array([250, 200, 10]), np.array([10, 40, 90]))
               for _ in range(4)] for _ in range(2)]
    b["images"] = torch.from_numpy(np.array(frames)).permute(0, 1, 4, 2, 3).contiguous()
    noise = m.rssm.draw_noise((2, 4), torch.Generator().manual_seed(0))
    first = None
    for _ in range(25):
        loss, met = m(b, noise, train)
        opt.zero_grad()
        loss.backward()
        opt.step()
        first = first if first is not None else met["loss/image"].item()
    assert met["loss/image"].item() < 0.5 * first


def test_open_loop_terms_train_the_imagined_rollout() -> None:
    """With open_loop_scale, the prior rolled open-loop from the first frame is trained towards the later
    posteriors and the reward labels: its KL falls faster than without the terms."""
    b = batch(B=4, T=5)
    b["mask"][:] = True
    b["reward_mask"][:] = True
    rng = np.random.default_rng(1)
    points = rng.uniform(0.2, 0.8, (4, 5, 2))  # a dot that each action sends to its pixel
    b["images"] = torch.from_numpy(np.array([[render(q, 0.8, 16, np.array([250, 200, 10]), np.array([10, 40, 90]))
                                              for q in seq] for seq in points])).permute(0, 1, 4, 2, 3).contiguous()
    b["actions"] = torch.from_numpy(A.affordance(points[:, 1:], np.full((4, 4), 0.8)))
    b["reward"] = torch.from_numpy(points[..., 0]).float()  # the dot's column
    noise = make().rssm.draw_noise((4, 5), torch.Generator().manual_seed(0))
    open_kl, open_reward = {}, {}
    for scale in (0.0, 1.0):
        m = make()
        opt = torch.optim.Adam(m.parameters(), lr=3e-3, eps=1e-5)
        train = TRAIN.with_overrides({"open_loop_scale": str(scale), "free_nats": "0"})
        for _ in range(120):
            loss, met = m(b, noise, train)
            opt.zero_grad()
            loss.backward()
            opt.step()
        _, met = m(b, None, TRAIN.with_overrides({"open_loop_scale": "1", "free_nats": "0"}))
        open_kl[scale], open_reward[scale] = met["loss/open_kl"].item(), met["loss/open_reward"].item()
    assert open_kl[1.0] < 0.9 * open_kl[0.0] and open_reward[1.0] < 0.8 * open_reward[0.0]


def test_state_indexing_and_stack() -> None:
    s = RSSMState(torch.rand(2, 3, 5), torch.rand(2, 3, 4), torch.rand(2, 3, 8))
    assert s[1].shape == (3,) and s[:, 0].shape == (2,)
    st = RSSMState.stack([s[:, 0], s[:, 1]], 1)
    assert torch.equal(st.deter, s.deter[:, :2])


@pytest.mark.slow
def test_compiled_imagine_equals_eager() -> None:
    m = make()
    b = batch()
    start = m.observe(b["images"], b["actions"], b["mask"])[0, -1]
    acts = torch.rand(5, 6, 9)
    eager = {p: m.imagine(start, acts, precision=p) for p in ("float32", "bfloat16")}
    feats = eager["float32"]
    reward = m.reward(feats, feats[0, 0])
    sampled = lambda: m.imagine(start, acts, precision="float32", sample=True, generator=torch.Generator().manual_seed(3))  # noqa: E731
    eager_sampled = sampled()
    m.compile_imagine()
    torch.testing.assert_close(m.imagine(start, acts, precision="float32"), eager["float32"], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(m.reward(feats, feats[0, 0]), reward, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(sampled(), eager_sampled, atol=1e-5, rtol=1e-5)
    assert (m.imagine(start, acts, precision="bfloat16") - eager["bfloat16"]).abs().max() < 0.05
    m.compile_imagine(False)
    assert torch.equal(m.imagine(start, acts, precision="float32"), eager["float32"])


def test_checkpoints_with_the_unsplit_posterior_layer_load() -> None:
    """State dicts from before the posterior's Linear on [h, e] was split (post_hidden) load into the split layers."""
    m = make()
    sd = m.state_dict()
    old = {k: v for k, v in sd.items() if not k.startswith(("rssm.post_deter.", "rssm.post_embed."))}
    old["rssm.post_hidden.weight"] = torch.cat([sd["rssm.post_deter.weight"], sd["rssm.post_embed.weight"]], 1)
    old["rssm.post_hidden.bias"] = sd["rssm.post_embed.bias"]
    fresh = WorldModel(m.cfg)
    fresh.load_state_dict(old)
    b = batch()
    assert torch.equal(fresh.observe(b["images"], b["actions"], b["mask"]).feature, m.observe(b["images"], b["actions"], b["mask"]).feature)


def test_goal_conditioned_reward_head_tells_goals_apart() -> None:
    """The same frames labelled with two goals' distances (tasks sharing a scene): a head that sees the goal's
    features fits both labellings; a head of f_t alone can only average them."""
    base = batch(B=4, T=3, seed=5)
    base["mask"][:] = True
    base["reward_mask"][:] = True
    goals = torch.randint(0, 256, (2, 3, 16, 16), dtype=torch.uint8, generator=torch.Generator().manual_seed(9))
    b = {k: torch.cat([v, v]) for k, v in base.items() if k != "goal"}  # each sequence twice
    b["goal"] = goals.repeat_interleave(4, 0)  # first copy to goal 0, second to goal 1
    b["reward"] = torch.cat([torch.zeros(4, 3), torch.ones(4, 3)])
    errors = {}
    for conditioned in (True, False):
        torch.manual_seed(0)
        m = make(reward_goal=str(conditioned).lower())
        opt = torch.optim.Adam(m.parameters(), lr=3e-3)
        for _ in range(150):
            loss, met = m(b, None, TRAIN)
            opt.zero_grad()
            loss.backward()
            opt.step()
        feats = m.observe(b["images"], b["actions"], b["mask"]).feature
        goal_feats = m.features(b["goal"])
        pred = torch.stack([m.reward(feats[i], goal_feats[i]) for i in range(8)])
        errors[conditioned] = (pred - b["reward"]).abs().mean().item()
    assert errors[True] < 0.15 and errors[False] > 0.35


def test_reward_head_without_goal_conditioning_loads_from_old_configs() -> None:
    """A config saved before ``reward_goal`` existed describes a head of f_t alone."""
    old = {k: v for k, v in make().cfg.to_dict().items() if k != "reward_goal"}
    cfg = WorldModelConfig.from_dict(old)
    assert cfg.reward_goal is False and cfg.reward_input_size == cfg.feature_size
    m = WorldModel(cfg)
    feats = torch.rand(2, m.cfg.feature_size)
    assert m.reward(feats).shape == (2,)
    with pytest.raises(WorldModelInputError, match="goal-conditioned"):
        make().reward(feats)
