"""GMM proposals from ranked trajectories; the goal objective through a fake world model with a known optimum."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swim import actions as A
from swim.planning import (ActionBounds, GoalObjective, PlanningConfig, PlanningError, WorldModelAPI, cem, gmm_proposals,
                           initial_proposals, plan)
from swim.planning.proposals import complete_with_cartesian, fit_length, rank_trajectories

BOUNDS = ActionBounds.for_robot(A.FRANKA)


class PointWorld:
    """A fake world model: a point p in R^3 that an affordance action sends to (u, v, depth) and a Cartesian
    action moves by its delta. Features f = (p, 1), so cos(f, (g, 1)) is 1 exactly at p = g. The reward head
    returns the distance |p - g_head|."""

    def __init__(self, head_goal: torch.Tensor | None = None) -> None:
        self.head_goal = head_goal

    def observe(self, images: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return images[:, -1, 0, 0, :3].float() / 255.0  # (1, 3): the start point is painted in the image (B, T, H, W, 3)

    def imagine(self, state: torch.Tensor, seqs: torch.Tensor) -> torch.Tensor:
        p = state.expand(seqs.shape[0], 3)
        out = []
        for t in range(seqs.shape[1]):
            a = seqs[:, t]
            aff = (a[:, 0] == 0)[:, None]
            p = torch.where(aff, a[:, 3:6], p + a[:, 6:9])
            out.append(torch.cat([p, torch.ones_like(p[:, :1])], dim=-1))
        return torch.stack(out, dim=1)

    def features(self, images: torch.Tensor) -> torch.Tensor:
        p = images[:, 0, 0, :3].float() / 255.0  # (N, H, W, 3)
        return torch.cat([p, torch.ones_like(p[:, :1])], dim=-1)

    def reward(self, features: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        if self.head_goal is None:
            return torch.zeros(features.shape[:-1])
        return (features[..., :3] - self.head_goal).norm(dim=-1)


def image_of(p) -> torch.Tensor:
    """(8, 8, 3) uint8 camera frame (channels-last) with the point p in pixel [0, 0]."""
    img = torch.zeros(8, 8, 3, dtype=torch.uint8)
    img[0, 0] = torch.tensor([round(x * 255) for x in p], dtype=torch.uint8)
    return img


def proposals(n: int, seed: int, length: int = 4) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    aff = A.affordance(rng.uniform(0, 1, (n, 1, 2)), rng.uniform(0.2, 1.0, (n, 1)))
    cart = A.cartesian(rng.normal(0, 0.05, (n, length - 1, 3)))
    return torch.from_numpy(np.concatenate([aff, cart], axis=1))


def test_fake_model_satisfies_the_protocol():
    assert isinstance(PointWorld(), WorldModelAPI)


def test_goal_objective_plans_to_the_goal_through_the_model():
    goal = (0.4, 0.6, 0.7)
    model = PointWorld()
    cfg = PlanningConfig.preset("debug").with_overrides({"reward_head_weight": "0"})
    objective = GoalObjective.from_images(model, image_of((0.1, 0.1, 0.5)), image_of(goal), cfg)
    result = cem(objective, proposals(300, 0), BOUNDS, iterations=5, num_elites=30)
    final = model.imagine(objective.state, result.plan[None])[0, -1, :3]
    torch.testing.assert_close(final, torch.tensor(goal), atol=0.03, rtol=0)
    assert result.score > result.best_per_iteration[0]


def test_reward_head_distance_enters_with_a_minus_sign_and_can_dominate():
    """With the cosine term's goal at A and the head's distance measured to B, a heavy head weight moves the plan to B."""
    goal_a, goal_b = (0.2, 0.2, 0.5), torch.tensor([0.8, 0.7, 0.9])
    model = PointWorld(head_goal=goal_b)
    state = model.observe(image_of((0.5, 0.5, 0.5))[None, None], torch.zeros(1, 0, 9))
    goal_feats = model.features(image_of(goal_a)[None])[0]
    props = proposals(300, 1)
    finals = {}
    for w in (0.0, 20.0):
        obj = GoalObjective(model, state, goal_feats, reward_head_weight=w, aggregate="last")
        res = cem(obj, props, BOUNDS, iterations=4, num_elites=30)
        finals[w] = model.imagine(state, res.plan[None])[0, -1, :3]
    assert torch.allclose(finals[0.0], torch.tensor(goal_a), atol=0.05)
    assert torch.allclose(finals[20.0], goal_b, atol=0.05)


def test_sum_and_last_aggregates():
    model = PointWorld()
    state = torch.tensor([[0.5, 0.5, 0.5]])
    goal = model.features(image_of((0.5, 0.5, 0.5))[None])[0]
    seq = A.cartesian(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]))[None]  # at the goal, then away
    seq = torch.from_numpy(seq)
    s_sum = GoalObjective(model, state, goal, reward_head_weight=0, aggregate="sum")(seq)
    s_last = GoalObjective(model, state, goal, reward_head_weight=0, aggregate="last")(seq)
    feats = model.imagine(state, seq)
    cos = torch.nn.functional.cosine_similarity(feats, goal.expand_as(feats), dim=-1)[0]
    torch.testing.assert_close(s_sum[0], cos.sum())
    torch.testing.assert_close(s_last[0], cos[-1])
    assert cos[0] == pytest.approx(1.0, abs=1e-4) and cos[1] < cos[0] - 1e-3


def test_wrong_goal_image_size_is_a_clear_error():
    with pytest.raises(PlanningError, match="goal image has shape"):
        GoalObjective.from_images(PointWorld(), image_of((0, 0, 0)), torch.zeros(16, 16, 3, dtype=torch.uint8),
                                  PlanningConfig.preset("debug"))


# ---- GMM proposals from ranked trajectories -------------------------------------------------------------

def make_rd(seed: int = 0):
    """Ten trajectories; trajectory i grasps at u = i / 10 and its frame features drift towards (i, 1)."""
    rng = np.random.default_rng(seed)
    feats, acts = [], []
    for i in range(10):
        n_aff, T = 3 if i % 2 else 4, 10 + i % 3
        aff = A.affordance(np.array([[i / 10 + 0.02, 0.5]] * n_aff), np.full(n_aff, 0.6), np.array([-np.pi / 4, 0.0]))
        cart = A.cartesian(rng.normal(0, 0.01, (T - n_aff, 3)) + np.array([0.03, 0.0, 0.0]))
        acts.append(np.concatenate([aff, cart]))
        angle = np.linspace(0, i / 10 * np.pi / 2, T + 1)
        feats.append(torch.from_numpy(np.stack([np.cos(angle), np.sin(angle), np.zeros(T + 1)], -1)).float())
    return feats, acts


def test_ranking_puts_trajectories_that_reach_the_goal_first():
    feats, _ = make_rd()
    goal = torch.tensor([np.cos(0.7 * np.pi / 2), np.sin(0.7 * np.pi / 2), 0.0]).float()
    order, dist = rank_trajectories(goal, feats, "last")
    assert order[0].item() == 7 and set(order[:3].tolist()) == {6, 7, 8}
    assert torch.all(dist[1:] >= dist[:-1])
    order_best, _ = rank_trajectories(goal, feats, "best")  # trajectories 7, 8, 9 all pass through the goal
    assert set(order_best[:3].tolist()) == {7, 8, 9}


def test_gmm_proposals_sample_valid_sequences_like_the_top_trajectories():
    feats, acts = make_rd()
    goal = torch.tensor([np.cos(0.3 * np.pi / 2), np.sin(0.3 * np.pi / 2), 0.0]).float()
    out = gmm_proposals(goal, feats, acts, n=1400, length=12, bounds=BOUNDS, top=2, rank_by="last", seed=3)
    assert out.seqs.shape == (1400, 12, 9)
    assert set(out.top.tolist()) == {2, 3} or set(out.top.tolist()) == {3, 4} or out.top[0].item() == 3
    A.validate(out.seqs.numpy(), A.FRANKA)
    u = out.seqs[:, 0, 3]
    top_u = torch.tensor([acts[int(i)][0, 3] for i in out.top])
    assert u.min() >= top_u.min() - 0.05 and u.max() <= top_u.max() + 0.05  # near the top trajectories' grasps
    patterns = {tuple(fit_length(acts[int(i)], 12)[:, 0]) for i in out.top}
    seen = {tuple(p) for p in out.seqs[..., 0].tolist()}
    assert seen <= patterns  # one mixture per mode pattern: patterns are never averaged
    again = gmm_proposals(goal, feats, acts, n=1400, length=12, bounds=BOUNDS, top=2, rank_by="last", seed=3)
    torch.testing.assert_close(out.seqs, again.seqs, rtol=0, atol=0)


def test_gmm_in_the_base_frame_transfers_between_cameras_and_follows_anchors():
    from swim.camera import Extrinsics, Intrinsics, deproject, project
    from swim.planning.proposals import TrajectoryGMM, View

    intr = Intrinsics.from_fovy(50.0, 64, 64)

    def cam(x: float, yaw: float) -> View:  # a camera at (x, -1, 0.5) looking along +y, turned by yaw
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])
        return View(intr, Extrinsics.from_rt(R, np.array([x, -1.0, 0.5])))

    grasp, lift = np.array([0.1, 0.2, 0.4]), np.array([0.1, 0.1, 0.55])
    views = [cam(0.05 * k, -0.02 * k) for k in range(4)]  # four episodes, each with its own camera
    seqs = []
    for v in views:
        uv, d = project(np.stack([grasp, lift]), v.intrinsics, v.extrinsics)
        seqs.append(np.concatenate([A.affordance(uv, d, np.zeros((2, 2))), A.cartesian(np.full((3, 3), 0.01, np.float32))]))
    seqs = np.stack(seqs).astype(np.float32)
    assert np.ptp(seqs[:, 0, 3]) > 0.02  # the same point is a different pixel in each camera
    now = cam(-0.05, -0.03)
    gmm = TrajectoryGMM(seed=0).fit(seqs, views)
    out = gmm.sample(50, np.random.default_rng(0), BOUNDS, now).numpy()
    points = deproject(out[:, :2, 3:5], out[:, :2, 5], now.intrinsics, now.extrinsics)
    np.testing.assert_allclose(points[:, 0], np.broadcast_to(grasp, (50, 3)), atol=5e-3)  # the same place, in a new camera (GMM spread: reg_covar)
    pixel = TrajectoryGMM(seed=0).fit(seqs).sample(50, np.random.default_rng(0), BOUNDS).numpy()
    assert np.abs(deproject(pixel[:, 0, 3:5], pixel[:, 0, 5], now.intrinsics, now.extrinsics) - grasp).max() > 0.01
    target = np.array([[0.2, 0.25, 0.35]])
    moved = gmm.sample(5, np.random.default_rng(1), BOUNDS, now, anchors=np.repeat(target, 2, 0)).numpy()
    p = deproject(moved[:, :2, 3:5], moved[:, :2, 5], now.intrinsics, now.extrinsics)
    np.testing.assert_allclose(p[:2, 0], np.repeat(target, 2, 0), atol=5e-3)  # anchored grasps sit on the anchors
    np.testing.assert_allclose(p[:2, 1] - p[:2, 0], np.repeat([lift - grasp], 2, 0), atol=5e-3)  # the motion follows
    np.testing.assert_allclose(p[2:, 0], np.repeat([grasp], 3, 0), atol=5e-3)  # the rest are not moved
    with pytest.raises(PlanningError, match="current camera"):
        gmm.sample(2, np.random.default_rng(0), BOUNDS)


def test_fit_length_pads_with_still_cartesian_actions():
    acts = make_rd()[1][0]
    padded = fit_length(acts, 15)
    assert padded.shape == (15, 9)
    assert np.all(padded[acts.shape[0]:, 0] == 1) and np.all(padded[acts.shape[0]:, 6:] == 0)
    assert fit_length(acts, 5).shape == (5, 9)


def test_affordance_proposals_are_completed_with_cartesian_steps():
    g = torch.from_numpy(A.affordance(np.full((5, 2, 2), 0.5), np.full((5, 2), 0.7)))
    out = complete_with_cartesian(g, 10, torch.Generator().manual_seed(0), bounds=BOUNDS)
    assert out.shape == (5, 10, 9)
    assert torch.all(out[:, :2, 0] == 0) and torch.all(out[:, 2:, 0] == 1)
    A.validate(out.numpy(), A.FRANKA)


def test_empty_rd_is_a_clear_error():
    with pytest.raises(PlanningError, match="R_D is empty"):
        gmm_proposals(torch.ones(3), [], [], n=10, length=12, bounds=BOUNDS)


# ---- Alg. 2 deployment in one call -----------------------------------------------------------------------

class FakeEpisode:
    def __init__(self, rgb: np.ndarray, actions: np.ndarray) -> None:
        self.rgb, self.actions = rgb, actions


def point_episodes(model: PointWorld, n: int = 8, seed: int = 0) -> list[FakeEpisode]:
    """Episodes whose frames show (pixel [0, 0]) where the point is after each action."""
    rng = np.random.default_rng(seed)
    eps = []
    for _ in range(n):
        acts = np.concatenate([A.affordance(rng.uniform(0.1, 0.9, (1, 2)), rng.uniform(0.3, 0.9, 1)),
                               A.sample_cartesian(rng, 5, std=0.03)])
        start = torch.tensor([[0.5, 0.5, 0.5]])
        points = torch.cat([start, model.imagine(start, torch.from_numpy(acts)[None])[0, :, :3]]).clamp(0, 1)
        eps.append(FakeEpisode(np.stack([image_of(p.tolist()).numpy() for p in points]), acts))
    return eps


def test_initial_proposals_and_cem_reach_the_goal_an_episode_reached():
    model = PointWorld()
    eps = point_episodes(model)
    goal_point = eps[3].rgb[-1, 0, 0] / 255.0  # where episode 3 ended
    cfg = PlanningConfig.preset("debug").with_overrides({"reward_head_weight": "0", "iterations": "4", "gmm_frame": "pixel"})
    objective = GoalObjective.from_images(model, image_of((0.5, 0.5, 0.5)), image_of(goal_point.tolist()), cfg)
    frames = [model.features(torch.from_numpy(e.rgb)) for e in eps]
    g_props = complete_with_cartesian(proposals(cfg.affordance_proposals, 3, length=2), 6, torch.Generator().manual_seed(0),
                                      bounds=BOUNDS)
    props, gmm = initial_proposals(objective.goal, frames, [e.actions for e in eps], g_props, cfg, BOUNDS, 6, seed=0)
    assert props.shape == (cfg.population, 6, 9) and gmm is not None and gmm.ranked[0].item() == 3
    torch.testing.assert_close(props[cfg.gmm_proposals:], g_props.float())  # G's follow the GMM's M, unchanged
    out = plan(objective, props, BOUNDS, cfg)
    final = model.imagine(torch.tensor([[0.5, 0.5, 0.5]]), out.plan[None])[0, -1, :3]
    torch.testing.assert_close(final, torch.from_numpy(goal_point).float(), atol=0.05, rtol=0)
    with pytest.raises(PlanningError, match="affordance-model proposals"):
        initial_proposals(objective.goal, frames, [e.actions for e in eps], g_props[:3], cfg, BOUNDS, 6, seed=0)


def test_replanning_starts_from_the_last_observed_frame():
    model = PointWorld()
    cfg = PlanningConfig.preset("debug").with_overrides({"reward_head_weight": "0"})
    frames = torch.stack([image_of((0.1, 0.1, 0.5)), image_of((0.3, 0.4, 0.6))])
    executed = torch.from_numpy(A.affordance(np.array([[0.3, 0.4]]), np.array([0.6])))
    obj = GoalObjective.from_images(model, frames, image_of((0.5, 0.5, 0.5)), cfg, executed=executed)
    torch.testing.assert_close(obj.state, torch.tensor([[0.3, 0.4, 0.6]]), atol=3e-3, rtol=0)
    with pytest.raises(PlanningError, match="executed actions have shape"):
        GoalObjective.from_images(model, frames, image_of((0.5, 0.5, 0.5)), cfg, executed=executed[:0])


def test_goal_feature_stoch_compares_only_the_named_part():
    """A feature [h, z] whose h dominates the cosine but says nothing about the goal: the full cosine ranks by h,
    goal_feature = stoch ranks by z alone."""

    class TwoPart(PointWorld):
        def imagine(self, state, seqs):  # h: large, favours sequences with a small first u; z: the point
            z = super().imagine(state, seqs)[..., :3]
            h = torch.stack([10.0 * (1 - seqs[:, :1, 3]).expand(-1, seqs.shape[1]), torch.ones(seqs.shape[:2])], -1)
            return torch.cat([h, z], -1)

        def feature_part(self, name):
            return {"deter": slice(0, 2), "stoch": slice(2, 5)}[name]

    model = TwoPart()
    goal = torch.tensor([10.0, 1.0, 0.8, 0.5, 0.5])  # h: the same constant for every goal image; z: the point (0.8, .5, .5)
    seqs = proposals(2, 1, length=1)
    seqs[0, 0, 3:6] = torch.tensor([0.8, 0.5, 0.5])  # reaches the goal point
    seqs[1, 0, 3:6] = torch.tensor([0.1, 0.5, 0.5])  # far from it, but h prefers it
    base = PlanningConfig.preset("debug").with_overrides({"reward_head_weight": "0"})
    state = torch.tensor([[0.5, 0.5, 0.5]])
    full = GoalObjective.from_config(model, state, goal, base)(seqs)
    stoch = GoalObjective.from_config(model, state, goal, base.with_overrides({"goal_feature": "stoch"}))(seqs)
    assert full[1] > full[0] and stoch[0] > stoch[1]
    with pytest.raises(PlanningError, match="feature_part"):
        GoalObjective.from_config(PointWorld(), state, goal[:4], base.with_overrides({"goal_feature": "stoch"}))
