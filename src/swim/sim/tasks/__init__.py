"""The six tasks (one module each) and their registry (:mod:`swim.sim.tasks.base`)."""
