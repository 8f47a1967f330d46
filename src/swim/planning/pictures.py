"""Pictures of a plan: the CEM proposals' affordance points and the chosen plan on the first frame."""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw
from torch import Tensor

from swim import actions as A

GMM_COLOUR = (60, 120, 255)
AFFORDANCE_COLOUR = (255, 160, 0)
PLAN_COLOUR = (230, 20, 20)


def draw_proposals(image: np.ndarray, proposals: Tensor, num_gmm: int, plan: Tensor | None = None,
                   scale: int = 4, max_points: int = 600) -> np.ndarray:
    """(H * scale, W * scale, 3) uint8: ``image`` (H, W, 3) with the first affordance pixel of each proposal
    (P, L, 9) (GMM proposals blue, the affordance model's orange; at most ``max_points`` of each) and the
    plan's affordance pixels in red, joined in execution order."""
    img = Image.fromarray(np.asarray(image, dtype=np.uint8)).resize((image.shape[1] * scale, image.shape[0] * scale), Image.NEAREST)
    draw = ImageDraw.Draw(img)
    W, H = img.size
    props = proposals.detach().cpu().numpy()
    groups = ((props[:num_gmm], GMM_COLOUR), (props[num_gmm:], AFFORDANCE_COLOUR))
    for seqs, colour in groups:
        for seq in seqs[:max_points]:
            aff = np.flatnonzero(seq[:, A.MODE_COLUMN] == A.MODE_AFFORDANCE)
            if aff.size:
                u, v = seq[aff[0], A.PIXEL]
                u, v = u * W, v * H
                draw.ellipse((u - 1.5, v - 1.5, u + 1.5, v + 1.5), fill=colour)
    if plan is not None:
        p = plan.detach().cpu().numpy()
        pts = [(u * W, v * H) for u, v in p[p[:, A.MODE_COLUMN] == A.MODE_AFFORDANCE][:, A.PIXEL]]
        if len(pts) > 1:
            draw.line(pts, fill=PLAN_COLOUR, width=2)
        for u, v in pts:
            draw.line((u - 5, v - 5, u + 5, v + 5), fill=PLAN_COLOUR, width=2)
            draw.line((u - 5, v + 5, u + 5, v - 5), fill=PLAN_COLOUR, width=2)
    return np.asarray(img)
