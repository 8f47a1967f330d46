"""Pictures of deployment for the report: imagined vs real rollouts with the goal, CEM proposals on the first frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from swim.data.episodes import Episode
from swim.eval.plotting import pyplot, save_figure
from swim.worldmodel.data import resize_frames, to_model_images
from swim.worldmodel.pictures import grid, save_png


def imagined_vs_real(model, episodes: list[Episode], goals: list[np.ndarray], path: str | Path) -> Path:
    """PNG: per episode, a row of real frames (goal last) and a row of W's open-loop imagination of the same
    actions from the first frame (the goal's W reconstruction last). ``model``: a :class:`WorldModel`."""
    S = model.cfg.image_size
    rows = []
    for ep, goal in zip(episodes, goals):
        real = resize_frames(np.concatenate([ep.rgb, goal[None]]), S)
        with torch.inference_mode():
            state = model.observe(to_model_images(ep.rgb[:1][None], S), torch.zeros(1, 0, 9))[:, -1]
            feats = model.imagine(state, torch.from_numpy(ep.actions[None]), precision="float32")[0]
            first = state.feature
            goal_f = model.features(to_model_images(goal[None], S))
            dec = model.decode(torch.cat([first, feats, goal_f]))
        rows += [real, (dec.movedim(-3, -1) * 255).round().to(torch.uint8).numpy()]
    path = Path(path)
    save_png(path, grid(rows))
    return path


def proposals_on_frame(frame: np.ndarray, proposals: np.ndarray, scores: np.ndarray | None, chosen: np.ndarray,
                       path: str | Path, title: str = "") -> Path:
    """PNG: the first mode-0 pixel (grasp) of every proposal on ``frame`` (coloured by score when given) and the
    chosen plan's mode-0 pixels joined in order (white)."""
    plt = pyplot()
    H, W = frame.shape[:2]
    fig, ax = plt.subplots(figsize=(4, 4), dpi=100)
    ax.imshow(frame, extent=(0, 1, 1, 0))
    first = proposals[:, 0]
    aff = first[:, 0] < 0.5
    sc = ax.scatter(first[aff, 3], first[aff, 4], s=4, c=None if scores is None else scores[aff],
                    cmap=None if scores is None else "viridis", alpha=0.6)
    if scores is not None:
        fig.colorbar(sc, ax=ax, fraction=0.046, label="CEM score")
    m0 = chosen[chosen[:, 0] < 0.5]
    ax.plot(m0[:, 3], m0[:, 4], "-o", color="white", markersize=5, markeredgecolor="black")
    ax.set_xlim(0, 1)
    ax.set_ylim(1, 0)
    ax.set_title(title, fontsize=8)
    ax.axis("off")
    fig.tight_layout()
    return save_figure(fig, path)
