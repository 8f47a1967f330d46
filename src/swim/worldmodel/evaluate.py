"""How well a W predicts robot episodes it never trained on: the measure beside the robot-data curve
(:mod:`swim.eval.curve`) of whether human-video pre-training helps W itself.

:func:`heldout_metrics` feeds whole episodes through W and reports, per pixel in W's image space (mean over frames):

* ``recon_mse``: the posterior's reconstruction of each frame (W sees the frame);
* ``open_loop_mse``: the prior rolled open-loop from the first frame's posterior through the episode's actions,
  decoded (W sees only the first frame and the actions: what planning relies on);
* ``kl_transition``: KL(posterior || prior) of the frames after the first (nats), the ELBO's prediction term.
"""

from __future__ import annotations

import torch

from swim.worldmodel.data import EpisodeSequences, collate
from swim.worldmodel.losses import masked_mean
from swim.worldmodel.model import WorldModel


@torch.no_grad()
def heldout_metrics(model: WorldModel, source: EpisodeSequences, batch_size: int = 16) -> dict[str, float]:
    """W's prediction of every (stable) episode of ``source`` from its first frame to its last; see the module
    docstring. Deterministic: the posterior and prior means, no sampling. Returns the three metrics and ``episodes``."""
    model.eval()
    sums = {"recon_mse": 0.0, "open_loop_mse": 0.0, "kl_transition": 0.0}
    counts = {"frames": 0, "later": 0}
    for start in range(0, len(source), batch_size):
        batch = collate([source.whole(i) for i in range(start, min(len(source), start + batch_size))])
        batch = {k: v.to(model.device) for k, v in batch.items()}
        mask = batch["mask"]
        x = model.preprocess(batch["images"])
        a = model.normalise_actions(batch["actions"])
        post, prior = model.filter(model.embed(x, mask).float(), a, None)
        recon = _frame_mse(model.decoder(post.feature[mask]), x[mask])
        proj = model.rssm.in_action(a)
        state, feats = post[:, 0], []
        for t in range(1, mask.shape[1]):
            state = model.rssm.prior_step(state, proj[:, t - 1], None)
            feats.append(state.feature)
        later = mask.clone()
        later[:, 0] = False
        n, m = int(mask.sum()), int(later.sum())
        sums["recon_mse"] += float(recon.sum())
        if m:
            imagined = torch.stack(feats, 1)[later[:, 1:]]
            sums["open_loop_mse"] += float(_frame_mse(model.decoder(imagined), x[later]).sum())
            kl = model.rssm.kl(post.stats.float(), prior.stats.float(), 0.5)
            sums["kl_transition"] += float(masked_mean(kl, later) * m)
        counts["frames"] += n
        counts["later"] += m
    return {"recon_mse": sums["recon_mse"] / max(1, counts["frames"]),
            "open_loop_mse": sums["open_loop_mse"] / max(1, counts["later"]),
            "kl_transition": sums["kl_transition"] / max(1, counts["later"]), "episodes": len(source)}


def _frame_mse(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error per frame (N,) of decoded frames (N, 3, H, W) against W's preprocessed targets."""
    return (pred.float() - target.float()).pow(2).flatten(1).mean(1)
