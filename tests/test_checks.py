"""The public functions refuse arrays of the wrong shape with a message that names the
argument, the expected shape and the given one; and their docstring examples hold."""

import doctest

import numpy as np
import pytest

from wscli.kinematics import ik, simulator
from wscli.rotations import (
    euler_xyx_from_matrix,
    matrix_from_euler_xyx,
    rotation_vector,
    skew,
    vee,
)


@pytest.mark.parametrize("call,message", [
    (lambda s: s.fk(np.zeros((5, 3))), r"q: expected shape \(N, 6\) or \(6,\), got shape \(5, 3\)"),
    (lambda s: s.outer_fk(np.zeros((2, 6))), r"theta: expected shape \(N, 3\)"),
    (lambda s: s.inner_fk(np.zeros((2, 2, 3))), r"r: expected shape \(N, 3\).*\(2, 2, 3\)"),
    (lambda s: s.bulk_outer_fk(np.zeros(4)), r"theta: .*got shape \(4,\)"),
    (lambda s: s.fk([["a"] * 6]), r"q: expected an array of numbers"),
    (lambda s: ik.solve_ik(s, np.zeros(2), np.eye(3)), r"o2: expected shape \(3,\)"),
    (lambda s: ik.solve_ik(s, [0, 0, np.nan], np.eye(3)), r"o2: expected finite values"),
    (lambda s: ik.solve_ik(s, np.zeros(3), np.eye(4)), r"R: expected shape \(\.\.\., 3, 3\)"),
    (lambda s: ik.solve_ik(s, np.zeros(3), 2 * np.eye(3)), r"R: expected rotation matrices"),
    (lambda s: ik.home_ik(s, np.zeros((4, 2)), np.eye(3)), r"o2: expected shape \(N, 3\)"),
    (lambda s: ik.home_ik(s, np.zeros((4, 3)), np.stack([np.eye(3)] * 3)),
     r"R: expected shape \(3, 3\) or \(4, 3, 3\), got shape \(3, 3, 3\)"),
])
def test_kinematics_refuse_wrong_shapes(sims, call, message):
    with pytest.raises(ValueError, match=message):
        call(sims["paper"])


@pytest.mark.parametrize("call,message", [
    (lambda: euler_xyx_from_matrix(np.eye(4)), r"R: expected shape \(\.\.\., 3, 3\), got "
                                               r"shape \(4, 4\)"),
    (lambda: euler_xyx_from_matrix(np.diag([1.0, 1.0, -1.0])), r"det \+1"),
    (lambda: euler_xyx_from_matrix(np.where(np.eye(3) > 0, np.nan, 0.0) + np.eye(3)[::-1]),
     "NaN entries"),
    (lambda: matrix_from_euler_xyx(np.zeros((2, 2))), r"angles: expected shape \(\.\.\., 3\)"),
    (lambda: skew(np.zeros(4)), r"v: expected shape \(\.\.\., 3\)"),
    (lambda: vee(np.zeros((3, 4))), r"S: expected shape \(\.\.\., 3, 3\)"),
    (lambda: rotation_vector(np.ones((2, 3, 3))), "R: expected rotation matrices"),
])
def test_rotations_refuse_what_is_not_a_rotation(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_a_batch_with_unassembled_samples_converts_to_angles():
    """Samples that did not assemble are NaN rotations: they give NaN angles, the rest their
    angles, so a whole FK batch converts at once."""
    R = matrix_from_euler_xyx(np.array([[0.1, 0.2, 0.1], [0.0, 0.0, 0.0]]))
    R[1] = np.nan
    out = euler_xyx_from_matrix(R)
    np.testing.assert_allclose(out[0], [0.1, 0.2, 0.1], atol=1e-12)
    assert np.isnan(out[1]).all()


@pytest.mark.parametrize("module", [simulator, ik])
def test_docstring_examples(module):
    """The worked examples in the docstrings (the home pose, the Section 8 pose) hold."""
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
