"""Hand-object detections in the schema of the published EPIC-KITCHENS-100 100DoH detections.

The release (``epic-kitchens-100-hand-object-bboxes``, files ``hand-objects/PXX/PXX_YY.pkl``) stores one
pickle per video holding a ``list`` of ``bytes``: one serialized protobuf ``Detections`` message per frame,
in frame order. The schema (proto3, package ``model.detections``)::

    message FloatVector     { float x = 1; float y = 2; }
    message BBox            { float left = 1; float top = 2; float right = 3; float bottom = 4; }
    message HandDetection   { BBox bbox = 1; float score = 2; HandState state = 3;
                              FloatVector object_offset = 4; HandSide side = 5; }
    message ObjectDetection { BBox bbox = 1; float score = 2; }
    message Detections      { string video_id = 1; int32 frame_number = 2;
                              repeated HandDetection hands = 3; repeated ObjectDetection objects = 4; }
    enum HandState { NO_CONTACT = 0; SELF_CONTACT = 1; ANOTHER_PERSON = 2; PORTABLE_OBJECT = 3; STATIONARY_OBJECT = 4; }
    enum HandSide  { LEFT = 0; RIGHT = 1; }

(the release names BBox field 1 ``top_left_x``; it is the left edge). Boxes are normalised to 0..1 of the
frame (x by width, y by height); ``object_offset`` is the vector from the hand box centre to the
interacted object's centre in the same normalised units, clipped to -1..1. ``frame_number`` is the
1-indexed EPIC frame number.

Reading never executes pickle content: a restricted unpickler that admits no globals beyond the few a
list of bytes needs, and a small protobuf wire-format codec written here (no ``protobuf`` dependency).
"""

from __future__ import annotations

import codecs
import io
import pickle
import struct
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from swim.atomic import atomic_write_bytes
from swim.errors import SwimError


class DetectionFormatError(SwimError, ValueError):
    """A detections file that is not in the published schema (the message names the file and the field)."""


class HandSide(IntEnum):
    LEFT = 0
    RIGHT = 1


class HandState(IntEnum):
    NO_CONTACT = 0
    SELF_CONTACT = 1
    ANOTHER_PERSON = 2
    PORTABLE_OBJECT = 3
    STATIONARY_OBJECT = 4

    @property
    def is_object_contact(self) -> bool:
        """Contact with a portable or stationary object (the states extraction treats as a grasp)."""
        return self in (HandState.PORTABLE_OBJECT, HandState.STATIONARY_OBJECT)


@dataclass(frozen=True)
class BBox:
    """Axis-aligned box, normalised 0..1 (x by frame width, y by frame height)."""

    left: float
    top: float
    right: float
    bottom: float

    @property
    def center(self) -> tuple[float, float]:
        return (0.5 * (self.left + self.right), 0.5 * (self.top + self.bottom))

    @property
    def area(self) -> float:
        return max(0.0, self.right - self.left) * max(0.0, self.bottom - self.top)

    def intersection(self, other: "BBox") -> "BBox | None":
        """The overlap of two boxes, or None where they do not overlap."""
        l, t = max(self.left, other.left), max(self.top, other.top)
        r, b = min(self.right, other.right), min(self.bottom, other.bottom)
        if r <= l or b <= t:
            return None
        return BBox(l, t, r, b)

    def as_array(self) -> np.ndarray:
        """(4,) float64 [left, top, right, bottom]."""
        return np.array([self.left, self.top, self.right, self.bottom], dtype=np.float64)


@dataclass(frozen=True)
class FloatVector:
    x: float
    y: float


@dataclass(frozen=True)
class HandDetection:
    bbox: BBox
    score: float
    state: HandState
    object_offset: FloatVector
    side: HandSide


@dataclass(frozen=True)
class ObjectDetection:
    bbox: BBox
    score: float


@dataclass
class FrameDetections:
    """Every hand and object detected in one frame (``frame_number`` is 1-indexed)."""

    video_id: str
    frame_number: int
    hands: list[HandDetection] = field(default_factory=list)
    objects: list[ObjectDetection] = field(default_factory=list)


# ---------------------------------------------------------------------------------------------
# protobuf wire format (proto3): varint (0), fixed64 (1), length-delimited (2), fixed32 (5)

_VARINT, _I64, _LEN, _I32 = 0, 1, 2, 5


class _WireError(ValueError):
    pass


def _put_varint(out: bytearray, value: int) -> None:
    if value < 0:  # proto3 encodes negative int32/enum as a 10-byte two's-complement varint
        value += 1 << 64
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return


def _put_key(out: bytearray, number: int, wire: int) -> None:
    _put_varint(out, (number << 3) | wire)


def _put_float(out: bytearray, number: int, value: float) -> None:
    # proto3 leaves default (zero) scalars out of the encoding; so do we, to match the published bytes
    if value != 0.0:
        _put_key(out, number, _I32)
        out += struct.pack("<f", float(value))


def _put_int(out: bytearray, number: int, value: int) -> None:
    if value != 0:
        _put_key(out, number, _VARINT)
        _put_varint(out, int(value))


def _put_bytes(out: bytearray, number: int, data: bytes, always: bool = False) -> None:
    if data or always:
        _put_key(out, number, _LEN)
        _put_varint(out, len(data))
        out += data


def _fields(buf: bytes) -> Iterable[tuple[int, int, object]]:
    """Yield (field number, wire type, value) of one message; value is int, bytes or a 4/8-byte chunk."""
    pos, n = 0, len(buf)

    def varint() -> int:
        nonlocal pos
        shift = result = 0
        while True:
            if pos >= n:
                raise _WireError("truncated varint")
            b = buf[pos]
            pos += 1
            result |= (b & 0x7F) << shift
            if not b & 0x80:
                return result
            shift += 7
            if shift > 63:
                raise _WireError("varint longer than 10 bytes")

    while pos < n:
        key = varint()
        number, wire = key >> 3, key & 7
        if number == 0:
            raise _WireError("field number 0")
        if wire == _VARINT:
            yield number, wire, varint()
        elif wire == _I32 or wire == _I64:
            size = 4 if wire == _I32 else 8
            if pos + size > n:
                raise _WireError(f"truncated fixed{size * 8} field {number}")
            yield number, wire, buf[pos : pos + size]
            pos += size
        elif wire == _LEN:
            size = varint()
            if pos + size > n:
                raise _WireError(f"truncated length-delimited field {number}")
            yield number, wire, buf[pos : pos + size]
            pos += size
        else:
            raise _WireError(f"unsupported wire type {wire} in field {number}")


def _int32(v: int) -> int:
    v &= (1 << 64) - 1
    return v - (1 << 64) if v >= 1 << 63 else v


def _float(wire: int, value: object, name: str) -> float:
    if wire != _I32:
        raise _WireError(f"field {name!r} has wire type {wire}, expected fixed32 float")
    return struct.unpack("<f", value)[0]  # type: ignore[arg-type]


def _expect(wire: int, want: int, name: str) -> None:
    if wire != want:
        raise _WireError(f"field {name!r} has wire type {wire}, expected {want}")


def _encode_bbox(b: BBox) -> bytes:
    out = bytearray()
    for i, v in enumerate((b.left, b.top, b.right, b.bottom), start=1):
        _put_float(out, i, v)
    return bytes(out)


def _decode_bbox(buf: bytes) -> BBox:
    vals = [0.0, 0.0, 0.0, 0.0]
    names = ("bbox.left", "bbox.top", "bbox.right", "bbox.bottom")
    for number, wire, value in _fields(buf):
        if 1 <= number <= 4:
            vals[number - 1] = _float(wire, value, names[number - 1])
    return BBox(*vals)


def _encode_vector(v: FloatVector) -> bytes:
    out = bytearray()
    _put_float(out, 1, v.x)
    _put_float(out, 2, v.y)
    return bytes(out)


def _decode_vector(buf: bytes) -> FloatVector:
    x = y = 0.0
    for number, wire, value in _fields(buf):
        if number == 1:
            x = _float(wire, value, "object_offset.x")
        elif number == 2:
            y = _float(wire, value, "object_offset.y")
    return FloatVector(x, y)


def _encode_hand(h: HandDetection) -> bytes:
    out = bytearray()
    _put_bytes(out, 1, _encode_bbox(h.bbox), always=True)
    _put_float(out, 2, h.score)
    _put_int(out, 3, int(h.state))
    _put_bytes(out, 4, _encode_vector(h.object_offset), always=True)
    _put_int(out, 5, int(h.side))
    return bytes(out)


def _decode_hand(buf: bytes) -> HandDetection:
    bbox, score, state, offset, side = BBox(0, 0, 0, 0), 0.0, 0, FloatVector(0, 0), 0
    for number, wire, value in _fields(buf):
        if number == 1:
            _expect(wire, _LEN, "hands.bbox")
            bbox = _decode_bbox(value)  # type: ignore[arg-type]
        elif number == 2:
            score = _float(wire, value, "hands.score")
        elif number == 3:
            _expect(wire, _VARINT, "hands.state")
            state = _int32(value)  # type: ignore[arg-type]
        elif number == 4:
            _expect(wire, _LEN, "hands.object_offset")
            offset = _decode_vector(value)  # type: ignore[arg-type]
        elif number == 5:
            _expect(wire, _VARINT, "hands.side")
            side = _int32(value)  # type: ignore[arg-type]
    if state not in HandState._value2member_map_:
        raise _WireError(f"field 'hands.state' = {state} is not a HandState (0..4)")
    if side not in HandSide._value2member_map_:
        raise _WireError(f"field 'hands.side' = {side} is not a HandSide (0 LEFT, 1 RIGHT)")
    return HandDetection(bbox, score, HandState(state), offset, HandSide(side))


def _encode_object(o: ObjectDetection) -> bytes:
    out = bytearray()
    _put_bytes(out, 1, _encode_bbox(o.bbox), always=True)
    _put_float(out, 2, o.score)
    return bytes(out)


def _decode_object(buf: bytes) -> ObjectDetection:
    bbox, score = BBox(0, 0, 0, 0), 0.0
    for number, wire, value in _fields(buf):
        if number == 1:
            _expect(wire, _LEN, "objects.bbox")
            bbox = _decode_bbox(value)  # type: ignore[arg-type]
        elif number == 2:
            score = _float(wire, value, "objects.score")
    return ObjectDetection(bbox, score)


def encode_frame(det: FrameDetections) -> bytes:
    """Serialize one frame as a protobuf ``Detections`` message (the published bytes)."""
    out = bytearray()
    _put_bytes(out, 1, det.video_id.encode("utf-8"))
    _put_int(out, 2, int(det.frame_number))
    for h in det.hands:
        _put_bytes(out, 3, _encode_hand(h), always=True)
    for o in det.objects:
        _put_bytes(out, 4, _encode_object(o), always=True)
    return bytes(out)


def decode_frame(buf: bytes) -> FrameDetections:
    """Parse one protobuf ``Detections`` message; raises ValueError naming the bad field."""
    det = FrameDetections(video_id="", frame_number=0)
    for number, wire, value in _fields(buf):
        if number == 1:
            _expect(wire, _LEN, "video_id")
            try:
                det.video_id = value.decode("utf-8")  # type: ignore[union-attr]
            except UnicodeDecodeError as e:
                raise _WireError(f"field 'video_id' is not UTF-8 ({e})") from None
        elif number == 2:
            _expect(wire, _VARINT, "frame_number")
            det.frame_number = _int32(value)  # type: ignore[arg-type]
        elif number == 3:
            _expect(wire, _LEN, "hands")
            det.hands.append(_decode_hand(value))  # type: ignore[arg-type]
        elif number == 4:
            _expect(wire, _LEN, "objects")
            det.objects.append(_decode_object(value))  # type: ignore[arg-type]
    return det


# ---------------------------------------------------------------------------------------------
# the pickle container


def _latin1_encode(obj: object, encoding: str = "utf-8") -> bytes:
    # protocol-2 pickles store bytes as _codecs.encode(str, "latin1"); only that use is admitted
    if not isinstance(obj, str) or encoding != "latin1":
        raise pickle.UnpicklingError("_codecs.encode is admitted only as encode(str, 'latin1')")
    return codecs.encode(obj, "latin1")


class _ListOfBytesUnpickler(pickle.Unpickler):
    """Admits only what a pickled ``list`` of ``bytes`` needs; any other global is refused, never imported."""

    _ALLOWED = {("builtins", "list"): list, ("builtins", "bytes"): bytes, ("__builtin__", "bytes"): bytes,
                ("_codecs", "encode"): _latin1_encode}

    def find_class(self, module: str, name: str) -> object:
        try:
            return self._ALLOWED[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(f"global {module}.{name} is not allowed in a detections pickle") from None


def _load_list_of_bytes(path: Path) -> list[bytes]:
    try:
        data = path.read_bytes()
    except OSError as e:
        raise DetectionFormatError(f"{path}: cannot read detections file ({e.strerror})") from None
    if not data:
        raise DetectionFormatError(f"{path}: detections file is empty; expected a pickled list of serialized Detections")
    try:
        obj = _ListOfBytesUnpickler(io.BytesIO(data)).load()
    except Exception as e:  # a malformed pickle can raise nearly anything; all mean the same to the user
        raise DetectionFormatError(
            f"{path}: malformed detections pickle ({type(e).__name__}: {e}); expected a pickled list of "
            "serialized protobuf Detections (hand-objects/PXX/PXX_YY.pkl of the EPIC-KITCHENS-100 release)"
        ) from None
    if not isinstance(obj, list):
        raise DetectionFormatError(f"{path}: the pickle holds a {type(obj).__name__}, expected a list of bytes (one per frame)")
    for i, item in enumerate(obj):
        if not isinstance(item, (bytes, bytearray)):
            raise DetectionFormatError(f"{path}: entry {i} is a {type(item).__name__}, expected bytes (a serialized Detections)")
    return obj


def read_video_detections(path: str | Path, expected_video_id: str | None = None) -> dict[int, FrameDetections]:
    """Read one video's detections pickle: ``{frame_number (1-indexed): FrameDetections}``.

    Raises DetectionFormatError naming the file (and the entry and field) when the pickle is malformed,
    holds anything but a list of bytes, a message does not decode, or a frame belongs to a video other than
    ``expected_video_id``.
    """
    path = Path(path)
    out: dict[int, FrameDetections] = {}
    for i, buf in enumerate(_load_list_of_bytes(path)):
        try:
            det = decode_frame(bytes(buf))
        except _WireError as e:
            raise DetectionFormatError(f"{path}: entry {i}: {e}; not a protobuf Detections message") from None
        if expected_video_id is not None and det.video_id != expected_video_id:
            raise DetectionFormatError(
                f"{path}: entry {i} field 'video_id' is {det.video_id!r}, expected {expected_video_id!r}: "
                "this detections file belongs to another video; check the --detections folder"
            )
        if det.frame_number < 1:
            raise DetectionFormatError(f"{path}: entry {i} field 'frame_number' is {det.frame_number}; frames are 1-indexed")
        out[det.frame_number] = det
    return out


def write_video_detections(path: str | Path, video_id: str, frames: Sequence[FrameDetections]) -> Path:
    """Write one video's detections as the release does (atomically): a pickled list of ``Detections`` bytes.

    ``frames`` should be in frame order; each frame's ``video_id`` must equal ``video_id``.
    """
    path = Path(path)
    blobs = []
    for det in frames:
        if det.video_id != video_id:
            raise ValueError(f"{path}: frame {det.frame_number} has video_id {det.video_id!r}, expected {video_id!r}")
        blobs.append(encode_frame(det))
    atomic_write_bytes(path, pickle.dumps(blobs, protocol=4))
    return path


def detections_path(root: str | Path, video_id: str) -> Path:
    """``root/PXX/PXX_YY.pkl``, the release layout (``video_id`` = ``PXX_YY``)."""
    participant = video_id.split("_")[0]
    return Path(root) / participant / f"{video_id}.pkl"


# ---------------------------------------------------------------------------------------------
# raw 100DoH detector output

# the detector regresses the offset magnitude scaled by 1e-4 relative to pixels (its demo multiplies by 10000)
_OFFSET_SCALE = 1e4


def from_raw_100doh(
    video_id: str,
    frame_number: int,
    hand_dets: np.ndarray | None,
    obj_dets: np.ndarray | None,
    width: int,
    height: int,
) -> FrameDetections:
    """Convert one frame of raw 100DoH output (pixels) to the release schema (normalised).

    hand_dets: (N, 10) [x1, y1, x2, y2, score, state, offset_magnitude, offset_dx, offset_dy, side]
    (side 0 left, 1 right); obj_dets: (M, 5) [x1, y1, x2, y2, score] (extra columns are ignored).
    Either may be None (the detector returns None when it finds nothing).
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"from_raw_100doh: width and height must be positive, got {width}x{height}")

    def box(row: np.ndarray) -> BBox:
        c = np.clip([row[0] / width, row[1] / height, row[2] / width, row[3] / height], 0.0, 1.0)
        return BBox(float(c[0]), float(c[1]), float(c[2]), float(c[3]))

    hands: list[HandDetection] = []
    if hand_dets is not None and len(hand_dets):
        h = np.asarray(hand_dets, dtype=np.float64)
        if h.ndim != 2 or h.shape[1] < 10:
            raise ValueError(f"hand_dets of frame {frame_number} has shape {h.shape}, expected (N, 10)")
        for row in h:
            state, side = int(round(row[5])), int(round(row[9]))
            if state not in HandState._value2member_map_:
                raise ValueError(f"hand_dets of frame {frame_number}: column 5 (state) = {row[5]}, expected 0..4")
            if side not in HandSide._value2member_map_:
                raise ValueError(f"hand_dets of frame {frame_number}: column 9 (side) = {row[9]}, expected 0 or 1")
            mag = row[6] * _OFFSET_SCALE
            off = FloatVector(float(np.clip(mag * row[7] / width, -1, 1)), float(np.clip(mag * row[8] / height, -1, 1)))
            hands.append(HandDetection(box(row), float(row[4]), HandState(state), off, HandSide(side)))
    objects: list[ObjectDetection] = []
    if obj_dets is not None and len(obj_dets):
        o = np.asarray(obj_dets, dtype=np.float64)
        if o.ndim != 2 or o.shape[1] < 5:
            raise ValueError(f"obj_dets of frame {frame_number} has shape {o.shape}, expected (M, 5)")
        objects = [ObjectDetection(box(row), float(row[4])) for row in o]
    return FrameDetections(video_id, int(frame_number), hands, objects)
