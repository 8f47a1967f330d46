"""Small synthetic data sets with known truth, for tests, benchmarks and docs (the real sets come from
``swim humanvideo`` / ``swim extract`` and ``swim collect``):

* :mod:`~swim.synthetic.epic`: a planar EPIC-KITCHENS-layout video set with exact homographies (extraction);
* :mod:`~swim.synthetic.handles`: affordance clips of handles whose contacts and pull G can learn (G);
* :mod:`~swim.synthetic.squares`: clips and robot episodes of a square that actions move (W).

The synthetic human videos of the built-in benchmark are a part of their own, :mod:`swim.humanvideo` (a MuJoCo
kitchen and hand behind ``swim humanvideo``), not a test set.
"""
