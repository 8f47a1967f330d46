"""The detection schema: wire-format round trips, cross-checked against the protobuf library, and bad files."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from swim.video.detections import (
    BBox,
    DetectionFormatError,
    FloatVector,
    FrameDetections,
    HandDetection,
    HandSide,
    HandState,
    ObjectDetection,
    decode_frame,
    detections_path,
    encode_frame,
    from_raw_100doh,
    read_video_detections,
    write_video_detections,
)


def _frames(video_id: str = "P01_01", n: int = 4) -> list[FrameDetections]:
    out = []
    for i in range(n):
        hands = [
            HandDetection(BBox(0.1 + 0.01 * i, 0.2, 0.3, 0.4), 0.9, HandState.PORTABLE_OBJECT, FloatVector(-0.125, 0.25), HandSide.RIGHT),
            HandDetection(BBox(0.6, 0.5, 0.7, 0.75), 0.5, HandState.NO_CONTACT, FloatVector(0.0, 0.0), HandSide.LEFT),
        ]
        objects = [ObjectDetection(BBox(0.25, 0.25, 0.5, 0.5), 0.75)] if i % 2 == 0 else []
        out.append(FrameDetections(video_id, i + 1, hands if i != 2 else [], objects))
    return out


def _pb_classes():
    """The published schema as protobuf classes, built from a descriptor written here."""
    pytest.importorskip("google.protobuf")
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    F = descriptor_pb2.FieldDescriptorProto
    fd = descriptor_pb2.FileDescriptorProto(name="swim_test_hoa.proto", package="model.detections", syntax="proto3")

    def msg(name, fields, enums=()):
        m = fd.message_type.add(name=name)
        for ename, values in enums:
            e = m.enum_type.add(name=ename)
            for vname, num in values:
                e.value.add(name=vname, number=num)
        for fname, num, ftype, label, tname in fields:
            f = m.field.add(name=fname, number=num, type=ftype, label=label)
            if tname:
                f.type_name = tname

    opt, rep = F.LABEL_OPTIONAL, F.LABEL_REPEATED
    msg("FloatVector", [("x", 1, F.TYPE_FLOAT, opt, None), ("y", 2, F.TYPE_FLOAT, opt, None)])
    msg("BBox", [(n, i + 1, F.TYPE_FLOAT, opt, None) for i, n in enumerate(("top_left_x", "top", "right", "bottom"))])
    msg(
        "HandDetection",
        [
            ("bbox", 1, F.TYPE_MESSAGE, opt, ".model.detections.BBox"),
            ("score", 2, F.TYPE_FLOAT, opt, None),
            ("state", 3, F.TYPE_ENUM, opt, ".model.detections.HandDetection.HandState"),
            ("object_offset", 4, F.TYPE_MESSAGE, opt, ".model.detections.FloatVector"),
            ("side", 5, F.TYPE_ENUM, opt, ".model.detections.HandDetection.HandSide"),
        ],
        enums=[("HandState", [(s.name, s.value) for s in HandState]), ("HandSide", [(s.name, s.value) for s in HandSide])],
    )
    msg("ObjectDetection", [("bbox", 1, F.TYPE_MESSAGE, opt, ".model.detections.BBox"), ("score", 2, F.TYPE_FLOAT, opt, None)])
    msg(
        "Detections",
        [
            ("video_id", 1, F.TYPE_STRING, opt, None),
            ("frame_number", 2, F.TYPE_INT32, opt, None),
            ("hands", 3, F.TYPE_MESSAGE, rep, ".model.detections.HandDetection"),
            ("objects", 4, F.TYPE_MESSAGE, rep, ".model.detections.ObjectDetection"),
        ],
    )
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("model.detections.Detections"))


def test_roundtrip_through_pickle(tmp_path: Path) -> None:
    frames = _frames()
    path = detections_path(tmp_path / "hand-objects", "P01_01")
    assert path == tmp_path / "hand-objects" / "P01" / "P01_01.pkl"
    write_video_detections(path, "P01_01", frames)
    got = read_video_detections(path, expected_video_id="P01_01")
    assert sorted(got) == [1, 2, 3, 4]
    assert got[3].hands == [] and got[2].objects == []
    h = got[1].hands[0]
    assert h.state is HandState.PORTABLE_OBJECT and h.side is HandSide.RIGHT
    assert h.object_offset == FloatVector(-0.125, 0.25)
    assert h.bbox.left == pytest.approx(0.1, abs=1e-7) and h.bbox.bottom == pytest.approx(0.4, abs=1e-7)
    assert got[1].hands[1].state is HandState.NO_CONTACT and got[1].hands[1].side is HandSide.LEFT
    assert got[1].objects[0].score == 0.75


def test_bytes_match_the_protobuf_library() -> None:
    Detections = _pb_classes()
    frame = _frames()[0]
    ours = encode_frame(frame)
    msg = Detections()
    msg.ParseFromString(ours)
    assert msg.video_id == "P01_01" and msg.frame_number == 1 and len(msg.hands) == 2
    assert msg.hands[0].state == 3 and msg.hands[0].side == 1
    assert msg.hands[0].object_offset.x == pytest.approx(-0.125)
    assert msg.objects[0].bbox.top_left_x == pytest.approx(0.25)
    # serialized by the library, decoded by us: the release path
    assert msg.SerializeToString() == ours
    assert decode_frame(msg.SerializeToString()).hands[0].bbox.top == pytest.approx(0.2)


def test_protocol2_pickle_of_library_bytes(tmp_path: Path) -> None:
    # older pickles store bytes through _codecs.encode; they must still load
    Detections = _pb_classes()
    blobs = []
    for f in _frames():
        m = Detections()
        m.ParseFromString(encode_frame(f))
        blobs.append(m.SerializeToString())
    path = tmp_path / "P01_01.pkl"
    path.write_bytes(pickle.dumps(blobs, protocol=2))
    assert len(read_video_detections(path, "P01_01")) == 4


class _Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned > /dev/null",))


def test_refuses_pickles_with_code(tmp_path: Path) -> None:
    path = tmp_path / "P01_01.pkl"
    path.write_bytes(pickle.dumps([_Evil()]))
    with pytest.raises(DetectionFormatError, match=r"P01_01\.pkl.*not allowed"):
        read_video_detections(path)


@pytest.mark.parametrize(
    "payload, match",
    [
        (b"", "empty"),
        (b"\x80\x04garbage", "malformed detections pickle"),
        (pickle.dumps({"a": 1}), "holds a dict"),
        (pickle.dumps([b"ok", 3]), "entry 1 is a int"),
        (pickle.dumps([b"\x0a\xff"]), "entry 0"),  # length prefix runs past the end
        (pickle.dumps([b"\x18\x09"]), "hands"),  # field 3 as varint: wrong wire type
    ],
)
def test_malformed_files_name_the_file(tmp_path: Path, payload: bytes, match: str) -> None:
    path = tmp_path / "P01_01.pkl"
    path.write_bytes(payload)
    with pytest.raises(DetectionFormatError, match=match) as e:
        read_video_detections(path)
    assert str(path) in str(e.value)


def test_truncated_pickle(tmp_path: Path) -> None:
    path = tmp_path / "P01_01.pkl"
    write_video_detections(path, "P01_01", _frames())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DetectionFormatError, match="malformed"):
        read_video_detections(path)


def test_detections_of_another_video(tmp_path: Path) -> None:
    path = tmp_path / "P01_02.pkl"
    write_video_detections(path, "P01_01", _frames("P01_01"))
    with pytest.raises(DetectionFormatError, match=r"video_id.*'P01_01'.*expected 'P01_02'"):
        read_video_detections(path, expected_video_id="P01_02")


def test_bad_enum_value() -> None:
    bad = bytearray(encode_frame(FrameDetections("P01_01", 1, [
        HandDetection(BBox(0, 0, 1, 1), 1.0, HandState.SELF_CONTACT, FloatVector(0, 0), HandSide.LEFT)
    ])))
    # the state byte follows the key 0x18 inside the hand message; 1 -> 9
    i = bad.index(0x18, 10)
    bad[i + 1] = 9
    with pytest.raises(ValueError, match="hands.state"):
        decode_frame(bytes(bad))


def test_from_raw_100doh() -> None:
    W, H = 456, 256
    # magnitude 0.002 (x1e4 = 20 px) along (0.6, 0.8) -> 12 px right, 16 px down
    hand = np.array([[45.6, 25.6, 91.2, 51.2, 0.95, 3, 0.002, 0.6, 0.8, 1]])
    obj = np.array([[100.0, 50.0, 500.0, 128.0, 0.8]])
    det = from_raw_100doh("P01_01", 7, hand, obj, W, H)
    h = det.hands[0]
    assert h.bbox.left == pytest.approx(0.1) and h.bbox.bottom == pytest.approx(0.2)
    assert h.state is HandState.PORTABLE_OBJECT and h.side is HandSide.RIGHT
    assert h.object_offset.x == pytest.approx(12 / W) and h.object_offset.y == pytest.approx(16 / H)
    assert det.objects[0].bbox.right == 1.0  # clipped to the frame
    assert from_raw_100doh("P01_01", 8, None, None, W, H).hands == []
    with pytest.raises(ValueError, match="column 9"):
        from_raw_100doh("P01_01", 9, np.array([[0, 0, 1, 1, 1, 0, 0, 0, 0, 4]]), None, W, H)
