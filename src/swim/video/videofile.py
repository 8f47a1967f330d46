"""Plain video files (mp4, mkv, avi, ... anything FFmpeg reads) through PyAV.

Frame ``N`` (1-indexed, as EPIC's ``start_frame``) is the N-th frame of the stream at its average frame
rate; a range is read by seeking to the key frame before it and decoding forward.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path
from typing import Sequence

import numpy as np

from swim.video.frames import FrameError, MissingFrameError, check_same_size


class VideoFile:
    """Frames of one video file by 1-indexed frame number (a FrameSource)."""

    def __init__(self, path: str | Path, video_id: str | None = None) -> None:
        import av  # local import: only video-file users pay for it

        self.path = Path(path)
        self.video_id = video_id or self.path.stem
        if not self.path.is_file():
            raise MissingFrameError(f"{self.path}: missing video file")
        try:
            with av.open(str(self.path)) as c:
                if not c.streams.video:
                    raise FrameError(f"{self.path}: no video stream")
                s = c.streams.video[0]
                self.fps = Fraction(s.average_rate or s.guessed_rate or 0)
                self.width, self.height = s.codec_context.width, s.codec_context.height
                self.num_frames = int(s.frames or 0)
        except av.FFmpegError as e:
            raise FrameError(f"{self.path}: cannot open video ({e})") from None
        if self.fps <= 0:
            raise FrameError(f"{self.path}: video stream has no frame rate")

    def read_range(self, start: int, stop: int) -> list[np.ndarray]:
        """Frames ``start..stop`` inclusive, (H, W, 3) uint8 RGB each."""
        import av

        if start < 1 or stop < start:
            raise FrameError(f"{self.path}: frame range {start}..{stop}; frames are 1-indexed and start <= stop")
        out: dict[int, np.ndarray] = {}
        try:
            with av.open(str(self.path)) as c:
                s = c.streams.video[0]
                tb = s.time_base
                t0 = s.start_time or 0
                if start > 1:
                    c.seek(int((start - 1) / self.fps / tb) + t0, stream=s, backward=True, any_frame=False)
                for frame in c.decode(s):
                    if frame.pts is None:
                        continue
                    index = int(round(float((frame.pts - t0) * tb * self.fps))) + 1
                    if index > stop:
                        break
                    if index >= start:
                        out[index] = frame.to_ndarray(format="rgb24")
        except av.FFmpegError as e:
            raise FrameError(f"{self.path}: decoding failed near frame {start} ({e}); the file is corrupt or truncated") from None
        missing = [f for f in range(start, stop + 1) if f not in out]
        if missing:
            raise MissingFrameError(f"{self.path}: frame {missing[0]} missing (video has fewer frames or is truncated)")
        return [out[f] for f in range(start, stop + 1)]

    def read_many(self, frames: Sequence[int]) -> dict[int, np.ndarray]:
        """The given frames (decoded in one forward pass over their span)."""
        wanted = sorted(set(frames))
        if not wanted:
            return {}
        got = self.read_range(wanted[0], wanted[-1])
        out = {f: got[f - wanted[0]] for f in wanted}
        check_same_size(out, lambda f: f"{self.path} frame {f}")
        return out
