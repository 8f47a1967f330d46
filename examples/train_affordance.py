"""Train the affordance model G on your own clip folder, then ask it where to grasp in one of your images.

    python examples/train_affordance.py CLIPS OUT [--preset debug|quick|paper] [--image frame.png]

CLIPS is a folder of affordance clips (`swim.data.clips`: what `swim extract` writes from your videos). G trains
into OUT (rerun to resume), and its contact points and post-grasp waypoints on --image (default: the first
frame of the first clip) are printed and drawn into OUT/prediction.png.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from swim.affordance import load
from swim.affordance.config import AffordanceConfig
from swim.affordance.sample import predict
from swim.affordance.train import train
from swim.data.clips import ClipDataset
from swim.video.frames import read_image


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("clips")
    p.add_argument("out")
    p.add_argument("--preset", default="quick")
    p.add_argument("--image", help="an RGB image to predict on (default: the first clip's first frame)")
    args = p.parse_args()

    train(AffordanceConfig.preset(args.preset), args.clips, args.out)
    model, _ = load(args.out)
    rgb = read_image(args.image, "--image") if args.image else ClipDataset(args.clips)[0].frames[0]
    g = predict(model, rgb)
    best = int(np.argmax(g.weights))
    print(f"grasp at (u, v) = {g.keypoints[best].round(3).tolist()} (weight {g.weights[best]:.2f}); "
          f"then move through {g.trajectory.round(3).tolist()}")

    picture = Image.fromarray(rgb).resize((rgb.shape[1] * 4, rgb.shape[0] * 4), Image.NEAREST)
    draw = ImageDraw.Draw(picture)
    W, H = picture.size
    for (u, v), w in zip(g.keypoints, g.weights):
        r = 3 + 8 * w
        draw.ellipse([u * W - r, v * H - r, u * W + r, v * H + r], outline=(255, 60, 60), width=2)
    path = [(g.keypoints[best][0] * W, g.keypoints[best][1] * H)] + [(u * W, v * H) for u, v in g.trajectory]
    draw.line(path, fill=(60, 200, 255), width=2)
    picture.save(Path(args.out) / "prediction.png")
    print(f"drawn in {Path(args.out) / 'prediction.png'}")


if __name__ == "__main__":
    main()
