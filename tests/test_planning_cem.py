"""CEM on objectives with known optima; projection onto valid hybrid actions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from swim import actions as A
from swim.planning import ActionBounds, PlanningConfig, PlanningError, cem, plan, project

BOUNDS = ActionBounds.for_robot(A.FRANKA)
L = 6
N_AFF = 2  # mode pattern: 2 affordance steps, then Cartesian ones


def random_seqs(n: int, seed: int, n_aff: int = N_AFF, length: int = L) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    aff = A.affordance(rng.uniform(0, 1, (n, n_aff, 2)), rng.uniform(0.3, 1.5, (n, n_aff)),
                       rng.choice(A.ROTATION_VALUES, (n, n_aff, 2)))
    cart = A.cartesian(rng.normal(0, 0.05, (n, length - n_aff, 3)))
    return torch.from_numpy(np.concatenate([aff, cart], axis=1))


def target_seq() -> torch.Tensor:
    aff = A.affordance(np.array([[0.3, 0.7], [0.62, 0.41]]), np.array([0.8, 1.1]),
                       np.array([[-math.pi / 4, 0.0], [-math.pi / 2, -math.pi / 4]]))
    cart = A.cartesian(np.array([[0.02, -0.03, 0.04]] * (L - N_AFF)))
    return torch.from_numpy(np.concatenate([aff, cart]))


def bowl(target: torch.Tensor):
    """Quadratic bowl in every used entry, maximum 0 at ``target``."""
    def objective(seqs: torch.Tensor) -> torch.Tensor:
        return -((seqs - target) ** 2).sum(dim=(1, 2))
    return objective


def test_project_makes_valid_actions():
    wild = torch.randn(64, L, A.DIM, generator=torch.Generator().manual_seed(0)) * 3
    out = project(wild, ActionBounds.for_robot(A.STRETCH))
    A.validate(out.numpy(), A.STRETCH)  # raises on any invalid entry
    assert set(out[..., 0].unique().tolist()) <= {0.0, 1.0}
    aff = out[..., 0] == 0
    assert torch.all(out[..., 2][aff] == 0)  # the Stretch has no pitch
    # snapping picks the nearest rotation
    x = torch.zeros(1, 1, A.DIM)
    x[..., 1] = -0.5  # nearer -pi/4 (-0.785) than 0
    x[..., 5] = 1.0
    assert project(x, BOUNDS)[0, 0, 1].item() == pytest.approx(-math.pi / 4)


def test_cem_finds_the_bowl_minimum_and_improves_monotonically():
    target = target_seq()
    result = cem(bowl(target), random_seqs(400, 1), BOUNDS, iterations=12, num_elites=40,
                 generator=torch.Generator().manual_seed(0))
    best0 = result.best_per_iteration[0]
    assert all(b >= a for a, b in zip(result.best_per_iteration, result.best_per_iteration[1:]))
    assert result.score > best0  # refits beat the initial proposals
    assert result.score > -1e-3, result.best_per_iteration
    torch.testing.assert_close(result.plan[:, 1:3], target[:, 1:3])  # discrete rotations found exactly
    torch.testing.assert_close(result.plan, target, atol=0.02, rtol=0)
    assert result.evaluations == 12 * 400
    assert result.elites.shape == (40, L, A.DIM)


def test_cem_keeps_mode_patterns_of_the_proposals():
    props = torch.cat([random_seqs(50, 2, n_aff=2), random_seqs(50, 3, n_aff=3)])
    patterns = {tuple(p) for p in props[..., 0].tolist()}
    result = cem(bowl(target_seq()), props, BOUNDS, iterations=3, num_elites=20)
    for seq in result.elites:
        assert tuple(seq[:, 0].tolist()) in patterns
    A.validate(result.elites.numpy(), A.FRANKA)


def test_initial_proposals_decide_the_basin_of_a_multimodal_objective():
    """Two optima: a wide shallow one and a narrow deep one far away. CEM climbs where it starts."""
    shallow, deep = 0.2, 0.85  # pixel u of the first grasp

    def objective(seqs: torch.Tensor) -> torch.Tensor:
        u = seqs[:, 0, 3]
        return 1.0 * torch.exp(-((u - shallow) / 0.15) ** 2) + 3.0 * torch.exp(-((u - deep) / 0.02) ** 2)

    def proposals(centre: float, n: int, seed: int) -> torch.Tensor:
        p = random_seqs(n, seed)
        p[:, 0, 3] = torch.from_numpy(np.random.default_rng(seed).uniform(centre - 0.1, centre + 0.1, n)).float()
        return p

    near_shallow = proposals(shallow, 300, 4)
    only_shallow = cem(objective, near_shallow, BOUNDS, iterations=3, num_elites=30)
    assert abs(only_shallow.plan[0, 3].item() - shallow) < 0.03
    assert only_shallow.score < 1.5

    mixed = torch.cat([near_shallow, proposals(deep, 20, 5)])
    with_deep = cem(objective, mixed, BOUNDS, iterations=3, num_elites=30)
    assert abs(with_deep.plan[0, 3].item() - deep) < 0.01
    assert with_deep.score > 2.9
    assert with_deep.origin >= 300  # the plan descends from one of the deep-basin proposals


def test_plan_is_deterministic_for_a_seed_and_uses_the_config():
    cfg = PlanningConfig.preset("debug")
    props = random_seqs(cfg.population, 6)
    a = plan(bowl(target_seq()), props, BOUNDS, cfg)
    b = plan(bowl(target_seq()), props, BOUNDS, cfg)
    torch.testing.assert_close(a.plan, b.plan, rtol=0, atol=0)
    assert a.evaluations == cfg.iterations * cfg.population
    assert len(a.best_per_iteration) == cfg.iterations
    assert a.diagnostics()["cem/evaluations"] == a.evaluations


def test_plan_sets_and_restores_torch_threads():
    before = torch.get_num_threads()
    seen = []

    def objective(seqs):
        seen.append(torch.get_num_threads())
        return bowl(target_seq())(seqs)

    plan(objective, random_seqs(40, 8), BOUNDS, PlanningConfig.preset("debug").with_overrides({"threads": "1"}))
    assert set(seen) == {1} and torch.get_num_threads() == before


def test_chunked_evaluation_gives_the_same_plan():
    props = random_seqs(120, 7)
    a = cem(bowl(target_seq()), props, BOUNDS, iterations=2, num_elites=12, chunk=0)
    b = cem(bowl(target_seq()), props, BOUNDS, iterations=2, num_elites=12, chunk=25)
    torch.testing.assert_close(a.plan, b.plan, rtol=0, atol=0)


def test_bad_inputs_give_clear_errors():
    with pytest.raises(PlanningError, match="expected \\(P, L, 9\\)"):
        cem(bowl(target_seq()), torch.zeros(10, 6, 7), BOUNDS)
    with pytest.raises(PlanningError, match="non-finite"):
        cem(lambda s: torch.full((s.shape[0],), float("nan")), random_seqs(10, 0), BOUNDS)
    with pytest.raises(PlanningError, match="shape \\(N,\\)"):
        cem(lambda s: torch.zeros(s.shape[0], 2), random_seqs(10, 0), BOUNDS)


def test_config_presets_and_validation():
    paper = PlanningConfig.preset("paper")
    assert (paper.gmm_proposals, paper.affordance_proposals, paper.iterations) == (1400, 600, 3)
    assert paper.population == 2000 and paper.num_elites == 200
    with pytest.raises(ValueError, match="elite_fraction"):
        PlanningConfig(elite_fraction=0.0)
    assert PlanningConfig.from_dict(paper.to_dict()) == paper


def test_proposal_picture_marks_grasps_and_the_plan():
    from swim.planning.pictures import AFFORDANCE_COLOUR, GMM_COLOUR, PLAN_COLOUR, draw_proposals

    props = random_seqs(4, 9)
    props[:2, 0, 3:5] = torch.tensor([0.25, 0.25])  # GMM proposals grasp top-left
    props[2:, 0, 3:5] = torch.tensor([0.75, 0.25])  # G's top-right
    plan_ = props[0].clone()
    plan_[:2, 3:5] = torch.tensor([[0.5, 0.75], [0.25, 0.75]])
    pic = draw_proposals(np.zeros((16, 16, 3), np.uint8), props, num_gmm=2, plan=plan_, scale=4)
    assert pic.shape == (64, 64, 3)
    assert tuple(pic[16, 16]) == GMM_COLOUR and tuple(pic[16, 48]) == AFFORDANCE_COLOUR
    assert tuple(pic[48, 32]) == PLAN_COLOUR and tuple(pic[48, 16]) == PLAN_COLOUR
    assert tuple(pic[2, 2]) == (0, 0, 0)


def test_per_source_refit_samples_a_mixture_not_hybrids():
    """Two proposal sets in two basins of equal height: a joint refit averages them into sequences in
    between; a per-source refit keeps each sample near its own parent's set."""
    def proposals(u: float, n: int, seed: int) -> torch.Tensor:
        p = random_seqs(n, seed)
        p[:, 0, 3] = torch.from_numpy(np.random.default_rng(seed).normal(u, 0.01, n)).float()
        return p

    def objective(seqs: torch.Tensor) -> torch.Tensor:
        u = seqs[:, 0, 3]
        return torch.exp(-((u - 0.2) / 0.05) ** 2) + torch.exp(-((u - 0.8) / 0.05) ** 2)

    props = torch.cat([proposals(0.2, 100, 1), proposals(0.8, 100, 2)])
    groups = torch.cat([torch.zeros(100), torch.ones(100)]).long()
    seen = {}

    def recording(seqs: torch.Tensor) -> torch.Tensor:
        seen.setdefault("u", []).append(seqs[:, 0, 3].clone())
        return objective(seqs)

    for refit in ("joint", "per_source"):
        seen.clear()
        cem(recording, props, BOUNDS, iterations=2, num_elites=40, groups=groups if refit == "per_source" else None,
            generator=torch.Generator().manual_seed(0))
        u = seen["u"][1]  # the refitted population
        between = ((u > 0.35) & (u < 0.65)).float().mean().item()
        if refit == "joint":
            assert between > 0.2  # one Gaussian over both sets: many samples in the valley
        else:
            assert between < 0.02
    with pytest.raises(PlanningError, match="groups"):
        cem(objective, props, BOUNDS, groups=groups[:5])


def test_rotations_are_inherited_and_explored():
    props = random_seqs(60, 3)
    props[:, :N_AFF, 1:3] = 0.0  # every proposal grasps at rotation (0, 0)
    seen = []

    def objective(seqs: torch.Tensor) -> torch.Tensor:
        seen.append(seqs.clone())
        return -seqs[:, 0, 3]

    cem(objective, props, BOUNDS, iterations=2, num_elites=20, generator=torch.Generator().manual_seed(0))
    assert torch.all(seen[1][:, :N_AFF, 1:3] == 0)  # inherited: no Gaussian over discrete values
    seen.clear()
    cem(objective, props, BOUNDS, iterations=2, num_elites=20, rotation_explore=0.5, generator=torch.Generator().manual_seed(0))
    changed = (seen[1][:, :N_AFF, 1:3] != 0).float().mean().item()
    assert 0.2 < changed < 0.45  # half redrawn, two thirds of those to another value


def test_project_keeps_grip_commands_only_where_the_bounds_allow_them():
    seqs = torch.from_numpy(np.stack([A.cartesian([0.01, 0.0, 0.0], A.GRIP_CLOSE), A.cartesian([0.0, 0.01, 0.0])]))
    seqs[1, A.GRIP_COLUMN] = -0.6  # a GMM's mix of a rotation into a Cartesian step's roll entry
    kept = project(seqs, ActionBounds(grip=False))
    assert kept[:, A.GRIP_COLUMN].tolist() == [0.0, 0.0]  # every other agent: the gripper is kept
    grips = project(seqs, ActionBounds(grip=True))
    assert grips[:, A.GRIP_COLUMN].tolist() == [A.GRIP_CLOSE, A.GRIP_OPEN]  # the Cartesian agent: rounded
    A.validate(grips.numpy(), A.FRANKA)
