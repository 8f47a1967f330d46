"""Fine-tune the world model W on your own LeRobot dataset folder, then see how well it predicts your robot's frames.

    python examples/finetune_on_lerobot.py LEROBOT OUT [--init W0] [--preset debug|quick|paper]
        [--action-key structured_action] [--action-map mode=0,roll=1,...] [--robot franka]

LEROBOT is a LeRobot v2.x or v3.0 dataset folder; its episodes become swim episodes in OUT/episodes
(`swim.data.lerobot`: --action-key names the 9-d hybrid action feature, --action-map which of its columns is
which). W is fine-tuned from --init (a W pre-trained on human clips: `swim worldmodel pretrain`), or trained from
scratch without it, into OUT/w, without a reward head (your data has no goal images); OUT/rollouts.png shows
your frames beside W's reconstructions and open-loop imagination. Rerun to resume.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from swim.data.lerobot import DEFAULT_ACTION_MAP, LeRobotImportConfig, import_lerobot
from swim.worldmodel.config import WorldModelJobConfig
from swim.worldmodel.data import EpisodeSequences, collate, sample_rng
from swim.worldmodel.pictures import reconstructions_and_rollouts, save_png
from swim.worldmodel.train import init_checkpoint, load, train


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("lerobot")
    p.add_argument("out")
    p.add_argument("--init", help="a pre-trained W folder (default: train from scratch)")
    p.add_argument("--preset", default="quick")
    p.add_argument("--action-key", default="structured_action")
    p.add_argument("--action-map", default=DEFAULT_ACTION_MAP)
    p.add_argument("--robot", default="franka")
    args = p.parse_args()
    out = Path(args.out)

    job = WorldModelJobConfig.preset(args.preset)
    episodes = out / "episodes"
    if not episodes.is_dir():  # an import that finished stays; delete OUT/episodes to import again
        cfg = LeRobotImportConfig(action_key=args.action_key, action_map=args.action_map, robot=args.robot,
                                  image_size=job.model.image_size)
        import_lerobot(args.lerobot, episodes, cfg)
    data = EpisodeSequences([str(episodes)], job.model.image_size, job.train.seq_len)
    data.check()
    if args.init:
        init_checkpoint(job, args.init)  # refused before training if it is no W of this preset's size
    result = train(job, data, out / "w", init=args.init)
    print(f"W trained {result.step} steps into {result.out}: " +
          ", ".join(f"{k} {v:.4g}" for k, v in sorted(result.metrics.items()) if "loss" in k))

    # your robot's frames beside W's reconstructions and its open-loop imagination of the same actions
    model, _ = load(out / "w")
    whole = EpisodeSequences([str(episodes)], model.cfg.image_size, seq_len=64)
    items = [whole.load(i, sample_rng(0, 0, i)) for i in range(min(4, len(whole)))]
    save_png(out / "rollouts.png", reconstructions_and_rollouts(model, collate(items)))
    print(f"real, reconstructed and imagined frames of {len(items)} episodes: {out / 'rollouts.png'}")

if __name__ == "__main__":
    main()
