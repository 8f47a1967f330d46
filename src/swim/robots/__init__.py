"""Real-robot adapters. Every command passes the safety limits of :mod:`swim.robots.safety` before a driver sees it."""
