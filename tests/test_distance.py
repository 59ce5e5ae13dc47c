"""The compiled distance transform against scipy's, to the last bit."""

import numpy as np
import pytest
from scipy import ndimage

from wscli.distance import edt


@pytest.mark.parametrize("shape, share", [((5, 6, 7), 0.5), ((30, 1, 40), 0.9),
                                          ((1, 1, 50), 0.98), ((40, 37, 29), 0.999),
                                          ((33, 17, 64), 0.7)])
def test_the_distance_transform_is_scipys_exactly(shape, share):
    """Random masks, from half zeros to a handful (lines with no zero on them included)."""
    mask = np.random.default_rng(len(shape) + shape[0]).random(shape) < share
    assert (~mask).any() and mask.any()
    assert np.array_equal(edt(mask), ndimage.distance_transform_edt(mask))


def test_the_distance_transform_of_solids_and_their_outsides():
    """A ball and a box with a slot, inside and out: the distances the band and the depth
    skipping read."""
    x, y, z = np.indices((48, 44, 40))
    ball = (x - 23.3) ** 2 + (y - 20.6) ** 2 + (z - 19.1) ** 2 < 17.2**2
    box = (x > 4) & (x < 40) & (y > 6) & (y < 30) & (z > 3) & (z < 35) & ~((y > 14) & (y < 17))
    for mask in (ball, ~ball, box, ~box):
        d = edt(mask)
        assert np.array_equal(d, ndimage.distance_transform_edt(mask))
        assert d.flags.c_contiguous and d.dtype == np.float64
    assert edt(ball).max() > 16.0  # a deep interior, not only the first layers


def test_numpy_selected_or_no_zero_voxel_goes_to_scipy(monkeypatch):
    """WSCLI_KERNEL=numpy is honoured (the kernel is not entered), and a mask without a zero
    voxel, where the envelopes would leave every distance infinite, takes scipy's answer."""
    from wscli import distance

    mask = np.random.default_rng(1).random((9, 8, 7)) < 0.8
    full = np.ones((6, 5, 4), dtype=bool)
    assert np.array_equal(edt(full), ndimage.distance_transform_edt(full))

    def kernel(_):
        raise AssertionError("the compiled kernel ran")

    monkeypatch.setattr(distance, "_pass", kernel)
    monkeypatch.setenv("WSCLI_KERNEL", "numpy")
    assert np.array_equal(edt(mask), ndimage.distance_transform_edt(mask))
