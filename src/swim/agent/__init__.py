"""A trained agent as one folder that deploys anywhere (:mod:`swim.agent.folder`): G, W's, R_D, the detector and the
config in safetensors and JSON, with a sha256 manifest that :func:`load` checks; a finished run is packed into one by
:func:`swim.eval.export.export_agent` (``swim agent export``)."""

from swim.agent.folder import TrainedAgent, load

__all__ = ["TrainedAgent", "load"]
