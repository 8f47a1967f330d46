"""``swim worldmodel pretrain | finetune | head | rollout``: train W on clips or episodes, refit its reward head to
one task, picture its rollouts."""

from __future__ import annotations

import argparse
from pathlib import Path

from swim.cli.common import add_config_args, config_from_args, print_json, holding


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("worldmodel", help="train the world model W and picture its rollouts")
    sub = parser.add_subparsers(dest="worldmodel_command", metavar="SUBCOMMAND", required=True)

    pre = sub.add_parser("pretrain", help="pre-train W on human affordance clips (actions m = 0)")
    pre.add_argument("--clips", required=True, help="affordance clip directory (swim.clips)")
    pre.add_argument("--out", required=True, help="output directory (rerun to resume)")
    add_config_args(pre)
    pre.set_defaults(func=_pretrain)

    fine = sub.add_parser("finetune", help="fine-tune W on robot episodes (from scratch without --init)")
    fine.add_argument("--episodes", required=True, nargs="+", help="episode directories (swim.episodes); several = joint")
    fine.add_argument("--init", help="a pre-trained W (output dir of pretrain); none = MBRL-Affordance baseline")
    fine.add_argument("--out", required=True, help="output directory (rerun to resume)")
    fine.add_argument("--rewards", default="efficientnet_lite0", choices=("efficientnet_lite0", "r3m", "none"),
                      help="train the reward head on each frame's distance to its task's goal image in this feature "
                           "space (labels cached in OUT/rewards.npz; default efficientnet_lite0); none: no reward head")
    fine.add_argument("--r3m-weights", help="R3M ResNet18 checkpoint file (with --rewards r3m)")
    add_config_args(fine)
    fine.set_defaults(func=_finetune)

    head = sub.add_parser("head", help="W with its reward head refitted to one task's episodes (the rest frozen): "
                                       "the W to plan that task with (swim deploy --world-model OUT)")
    head.add_argument("--model", required=True, help="a trained W (output dir of finetune)")
    head.add_argument("--episodes", required=True, nargs="+", help="the task's episode directories (swim.episodes)")
    head.add_argument("--out", required=True, help="output directory (a W: checkpoint/ and head.json)")
    head.add_argument("--rewards", default="efficientnet_lite0", choices=("efficientnet_lite0", "r3m"),
                      help="the goal-distance feature space of the labels (cached in OUT/rewards.npz; default "
                           "efficientnet_lite0, as finetune's)")
    head.add_argument("--r3m-weights", help="R3M ResNet18 checkpoint file (with --rewards r3m)")
    add_config_args(head)
    head.set_defaults(func=_head)

    roll = sub.add_parser("rollout", help="PNG of real frames, reconstructions and open-loop imagination")
    roll.add_argument("--model", required=True, help="a trained W (output dir of pretrain/finetune)")
    roll.add_argument("--episodes", required=True, nargs="+", help="episode directories")
    roll.add_argument("--out", required=True, help="PNG file to write")
    roll.add_argument("--count", type=int, default=4, help="episodes to show (default 4)")
    roll.add_argument("--context", type=int, default=1, help="frames observed before imagining (default 1)")
    roll.add_argument("--debug", action="store_true", help="show tracebacks")
    roll.set_defaults(func=_rollout)


def _job(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from swim.worldmodel.config import WorldModelJobConfig

    return config_from_args(WorldModelJobConfig, args)


def _report(result) -> int:  # type: ignore[no-untyped-def]
    print_json({"out": str(result.out), "step": result.step, "metrics": result.metrics, "precision": result.precision})
    return 0


def _pretrain(args: argparse.Namespace) -> int:
    from swim.worldmodel.data import ClipSequences
    from swim.worldmodel.train import train

    job = _job(args)
    source = ClipSequences(args.clips, job.model.image_size, job.train.clip_depth_range)
    return _report(train(job, source, args.out))


def _finetune(args: argparse.Namespace) -> int:
    from swim.data.lock import claim
    from swim.worldmodel.data import EpisodeSequences
    from swim.worldmodel.train import init_checkpoint, train

    job = _job(args)
    source = EpisodeSequences(args.episodes, job.model.image_size, job.train.seq_len)
    source.check()  # the episodes, the --init checkpoint and the feature backend before OUT is created or touched
    if args.init is not None:
        init_checkpoint(job, args.init)
    rewards = args.rewards != "none"
    backend = _backend(args) if rewards else None
    with claim(args.out, "swim worldmodel finetune"):
        if rewards:
            source.reward_fn = _reward_labels(args, backend)
        return _report(train(job, source, args.out, init=args.init))


def _head(args: argparse.Namespace) -> int:
    from swim.data.lock import claim
    from swim.worldmodel.data import EpisodeSequences
    from swim.worldmodel.head import HeadConfig, train
    from swim.worldmodel.train import load

    config = config_from_args(HeadConfig, args)
    _, job = load(args.model)  # the W and its image size before OUT is touched
    source = EpisodeSequences(args.episodes, job.model.image_size, job.train.seq_len)
    source.check()
    backend = _backend(args)
    with claim(args.out, "swim worldmodel head labels"):
        source.reward_fn = _reward_labels(args, backend)
    return _report(train(config, args.model, source, args.out))


def _backend(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """The feature backend of the reward labels, unless ``OUT/rewards.npz`` already holds them."""
    from swim.agents.rewards import LABELS
    from swim.features import make_backend

    return None if (Path(args.out) / LABELS).is_file() else make_backend(args.rewards, args.r3m_weights)


def _reward_labels(args: argparse.Namespace, backend):  # type: ignore[no-untyped-def]
    """The reward function of the goal-distance labels in ``OUT/rewards.npz``, computed with ``backend`` if absent."""
    from swim.agents.rewards import LABELS, compute_labels, load_labels, reward_fn

    path = Path(args.out) / LABELS
    if not path.is_file():
        compute_labels(args.episodes, backend, args.out, log=print)
    return reward_fn(load_labels(path, args.episodes))


@holding(lambda a: a.out, "swim worldmodel rollout")
def _rollout(args: argparse.Namespace) -> int:
    from swim.worldmodel.data import EpisodeSequences, collate, sample_rng
    from swim.worldmodel.pictures import reconstructions_and_rollouts, save_png
    from swim.worldmodel.train import load

    model, _ = load(args.model)
    # whole episodes (up to 64 frames) from their start, so the rollout is the real open-loop future
    source = EpisodeSequences(args.episodes, model.cfg.image_size, seq_len=64)
    items = [source.load(i, sample_rng(0, 0, i)) for i in range(min(args.count, len(source)))]
    save_png(Path(args.out), reconstructions_and_rollouts(model, collate(items), args.context, args.count))
    print_json({"out": args.out, "episodes": len(items)})
    return 0
