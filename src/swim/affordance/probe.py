"""Does G transfer to the robot's scenes? Contact rates of G's top proposal against random pixels in a crop.

For each episode of a simulated task: reset, cut a crop box around the target object (its privileged
position projected into the camera; the paper crops around detected objects), execute G's top proposal
(grasp + post-grasp waypoints) in the crop; reset to the same seed and execute a random-pixel proposal in
the same crop (the paper's "Pix" action space: uniform grasp pixel, depth from the depth image, random
rotation, post-grasp pixels uniform in the crop with the same depth model). Contact = the target moved.
Needs the simulator (``swim.sim``).
"""

from __future__ import annotations

import numpy as np

from swim import actions
from swim.affordance.config import AffordanceConfig
from swim.affordance.model import AffordanceModel
from swim.affordance.sample import depth_at, propose, proposal_depths
from swim.camera import Extrinsics, Intrinsics, project


def crop_box(obs: dict[str, np.ndarray], target_pos: np.ndarray, size: float) -> tuple[float, float, float, float]:
    """(u0, v0, u1, v1) of side ``size`` (normalised) centred on the target's projection, shifted inside the image."""
    uv, _ = project(np.asarray(target_pos, np.float64), Intrinsics.from_array(obs["intrinsics"]), Extrinsics(obs["extrinsics"]))
    half = size / 2
    u = float(np.clip(uv[0], half, 1 - half))
    v = float(np.clip(uv[1], half, 1 - half))
    return (u - half, v - half, u + half, v + half)


def random_proposal(
    obs: dict[str, np.ndarray], spec: actions.RobotActionSpec, box: tuple[float, float, float, float], config: AffordanceConfig, rng: np.random.Generator
) -> np.ndarray:
    """(1 + waypoints, 9): the "Pix" baseline with the same structure and depth model as G's proposals."""
    s = config.sample
    pixels = actions.sample_pixel(rng, 1 + s.waypoints, box)
    d0 = depth_at(obs["depth"], pixels[:1], s.depth_window) + spec.grasp_depth_offset
    depths = proposal_depths(d0, s.waypoints, rng, s, spec)[0]
    rotation = np.repeat(actions.sample_rotation(rng, 1, spec), 1 + s.waypoints, axis=0)
    return actions.validate(actions.affordance(pixels, depths.astype(np.float32), rotation), spec)


def _run(env, seed: int, plan: np.ndarray) -> bool:
    env.reset(seed=seed)
    info: dict = {}
    for action in plan:
        _, _, _, _, info = env.step(action)
    return bool(info.get("target_moved", False))


def probe(
    model: AffordanceModel, config: AffordanceConfig, task: str, episodes: int, *, seed: int = 0, crop: float = 0.3,
    image_size: int = 64,
) -> dict[str, float]:
    """Contact rates (fractions of ``episodes``) of G's top proposal and of random pixels in the crop."""
    from swim.sim.env import SwimEnv

    env = SwimEnv(task, image_size=image_size)
    spec = env.robot_spec
    hits_g = hits_r = 0
    try:
        for ep in range(episodes):
            s = seed + ep
            obs, info = env.reset(seed=s)
            box = crop_box(obs, info["privileged"]["target_pos"], crop)
            rng = np.random.default_rng([s, 1])
            plan_g = propose(model, obs["rgb"], obs["depth"], spec, 1, rng, config=config.sample, box=box, greedy_first=True)[0]
            plan_r = random_proposal(obs, spec, box, config, np.random.default_rng([s, 2]))
            hits_g += _run(env, s, plan_g)
            hits_r += _run(env, s, plan_r)
    finally:
        env.close()
    return {
        "task": task,
        "episodes": episodes,
        "contact_rate_affordance": hits_g / episodes,
        "contact_rate_random": hits_r / episodes,
    }
