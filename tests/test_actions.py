import math

import numpy as np
import pytest
import torch

from swim import actions as A


def test_layout_round_trip_batched():
    rng = np.random.default_rng(0)
    rot = A.sample_rotation(rng, 8, A.FRANKA)
    pix = A.sample_pixel(rng, 8)
    depth = rng.uniform(0.3, 1.5, 8).astype(np.float32)
    a0 = A.affordance(pix, depth, rot)
    a1 = A.sample_cartesian(rng, 8)
    batch = np.stack([a0, a1], axis=1)  # (8, 2, 9)
    assert batch.shape == (8, 2, A.DIM)
    dec = A.decode(batch)
    np.testing.assert_array_equal(dec.mode[:, 0], 0)
    np.testing.assert_array_equal(dec.mode[:, 1], 1)
    np.testing.assert_allclose(dec.pixel[:, 0], pix)
    np.testing.assert_allclose(dec.depth[:, 0], depth)
    np.testing.assert_allclose(dec.rotation[:, 0], rot)
    np.testing.assert_array_equal(dec.delta[:, 0], 0)  # unused in mode 0
    np.testing.assert_array_equal(dec.pixel[:, 1], 0)  # unused in mode 1
    again = A.encode(dec.mode, dec.rotation, dec.pixel, dec.depth, dec.delta)
    np.testing.assert_array_equal(again, batch)
    A.validate(batch, A.FRANKA)


def test_decode_works_on_torch():
    a = torch.as_tensor(A.affordance([0.2, 0.7], 0.9))
    dec = A.decode(a)
    assert isinstance(dec.pixel, torch.Tensor)
    assert torch.allclose(dec.pixel, torch.tensor([0.2, 0.7]))


def test_masks_per_mode_and_robot():
    m = A.mode_mask(np.array([0, 1]), A.STRETCH)
    assert m[0].tolist() == [True, True, False, True, True, True, False, False, False]
    assert m[1].tolist() == [True, True, False, False, False, False, True, True, True]  # mode 1: its grip in the roll entry
    # canonicalize drops the Stretch's unused pitch
    a = A.affordance([0.5, 0.5], 1.0, [-math.pi / 4, -math.pi / 2])
    assert A.canonicalize(a, A.STRETCH)[2] == 0.0


def test_cartesian_grip_commands():
    a = A.cartesian([[0.01, 0.0, 0.0]] * 3, [A.GRIP_KEEP, A.GRIP_CLOSE, A.GRIP_OPEN])
    assert a[:, A.GRIP_COLUMN].tolist() == [0.0, 1.0, -1.0]
    np.testing.assert_array_equal(A.canonicalize(a), a)  # a Cartesian action keeps its grip
    A.validate(a, A.FRANKA)
    assert A.cartesian([0.01, 0.0, 0.0])[A.GRIP_COLUMN] == A.GRIP_KEEP
    bad = a[1].copy()
    bad[A.GRIP_COLUMN] = 0.5
    with pytest.raises(A.ActionError, match="grip = 0.5"):
        A.validate(bad, A.FRANKA)


def test_samplers():
    rng = np.random.default_rng(1)
    rot = A.sample_rotation(rng, 2000, A.STRETCH)
    np.testing.assert_allclose(np.unique(rot[:, 0]), sorted(A.ROTATION_VALUES), atol=1e-6)
    assert np.all(rot[:, 1] == 0)
    d = A.sample_delta(rng, 20000)
    assert abs(d.std() - A.DELTA_STD) < 0.002 and abs(d.mean()) < 0.002
    p = A.sample_pixel(rng, 100, (0.2, 0.3, 0.4, 0.5))
    assert p[:, 0].min() >= 0.2 and p[:, 0].max() <= 0.4 and p[:, 1].min() >= 0.3 and p[:, 1].max() <= 0.5


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.full(9, np.nan, dtype=np.float32), "mode"),
        (A.affordance([1.2, 0.5], 1.0), "off the image"),
        (A.affordance([0.5, -0.1], 1.0), "off the image"),
        (A.affordance([0.5, 0.5], float("nan")), "not finite"),
        (A.affordance([0.5, 0.5], 1.0, [0.3, 0.0]), "roll"),
        (np.array([2, 0, 0, 0.5, 0.5, 1, 0, 0, 0], dtype=np.float32), "mode"),
        (np.zeros(7, dtype=np.float32), "shape"),
        (A.cartesian([0.0, 1.0, 0.0]), "exceeds"),
    ],
)
def test_validation_errors_are_clear(bad, message):
    with pytest.raises(A.ActionError, match=message):
        A.validate(bad, A.FRANKA)


def test_validation_names_the_batch_index():
    batch = np.stack([A.affordance([0.5, 0.5], 1.0), A.affordance([0.5, 1.5], 1.0)])
    with pytest.raises(A.ActionError, match=r"action\[1\]"):
        A.validate(batch)


def test_unknown_robot():
    with pytest.raises(A.ActionError, match="unknown robot"):
        A.spec_for("spot")
