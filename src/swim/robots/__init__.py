"""Old home of the safety layer; it lives in :mod:`swim.hardware.safety` now (this package re-exports it)."""
