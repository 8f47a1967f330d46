"""Training plumbing shared by G and W: checkpoints, metrics, RNG state, distributed set-up."""
