"""The extraction stage (``swim extract``): skin masks, homographies, contact and waypoint extraction from human video.

Its inputs are read by :mod:`swim.video` (annotations, frames, video files, the hand-object detection schema)."""
