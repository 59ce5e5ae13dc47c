"""Hypothesis properties of the cyclic solver, the XYX Euler angles, the 1-D root finder and the
npz round trip. Tolerances come from the conditioning of each problem, in units of EPS."""

import string

import numpy as np
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from wscli.kinematics.roots import sign_change_roots
from wscli.kinematics.triangle import cyclic_det, cyclic_matvec, cyclic_solve
from wscli.results import decode_npz, encode_npz
from wscli.rotations import euler_xyx_from_matrix, matrix_from_euler_xyx

EPS = np.finfo(float).eps
TWO_PI = 2.0 * np.pi
# Round trip matrix -> angles -> matrix: a few EPS, plus up to 2 |sin beta| <= 2e-12 where
# rotations.py treats |sin beta| < 1e-12 as gimbal lock (it drops entries of that size).
ROUND_TRIP_TOL = 2e-12 + 16 * EPS


def _units(draw, shape):
    """Entries in [-1, 1], those below 1e-6 set to 0 (no underflow in products of three)."""
    x = draw(hnp.arrays(np.float64, shape, elements=st.floats(-1, 1)))
    return np.where(np.abs(x) < 1e-6, 0.0, x)


@st.composite
def cyclic_systems(draw):
    """(a, b, f) of N systems with |det| >= 1e-2 s^3, s the largest entry: cond(M) < ~1e3."""
    n = draw(st.integers(1, 12))
    scale = 10.0 ** draw(hnp.arrays(np.float64, n, elements=st.integers(-3, 3)))
    a, b = _units(draw, (2, 3, n)) * scale
    f = _units(draw, (3, n))
    s = np.maximum(np.abs(a).max(axis=0), np.abs(b).max(axis=0))
    keep = (s > 0) & (np.abs(cyclic_det(a, b)) >= 1e-2 * s**3)
    assume(keep.any())
    return a[:, keep], b[:, keep], f[:, keep], s[keep]


def dense(a, b):
    """(N, 3, 3) matrices that cyclic_matvec applies, column k = M e_k."""
    eye = np.eye(3)[:, :, None] * np.ones(a.shape[1])
    return np.stack([cyclic_matvec(a, b, eye[:, k]) for k in range(3)], axis=-1).transpose(1, 0, 2)


@settings(max_examples=150, derandomize=True)
@given(cyclic_systems())
def test_cyclic_solve_inverts_matvec(sys):
    """M solve(f) = f to 8 EPS cond(M) |f| (backward stability of the adjugate solve)."""
    a, b, f, _ = sys
    r = np.abs(cyclic_matvec(a, b, cyclic_solve(a, b, f)) - f).max(axis=0)
    assert (r <= 8 * EPS * np.linalg.cond(dense(a, b)) * np.abs(f).max(axis=0)).all()


@settings(max_examples=150, derandomize=True)
@given(cyclic_systems())
def test_cyclic_det_and_solve_agree_with_dense_linalg(sys):
    """cyclic_det = det(M) to 100 EPS s^3; cyclic_solve = linalg.solve to 8 EPS cond(M)."""
    a, b, f, s = sys
    M = dense(a, b)
    assert (np.abs(cyclic_det(a, b) - np.linalg.det(M)) <= 100 * EPS * s**3).all()
    x, xn = cyclic_solve(a, b, f), np.linalg.solve(M, f.T[..., None])[..., 0].T
    err = np.abs(x - xn).max(axis=0)
    assert (err <= 8 * EPS * np.linalg.cond(M) * np.abs(xn).max(axis=0)).all()

_angle = st.floats(-TWO_PI, TWO_PI)
# beta 0 or pi exactly, or within 1e-9..1e-3 of either, on either side.
_near_lock = st.builds(lambda base, sign, e: base + sign * (10.0**e if e < 0 else 0.0),
                       st.sampled_from([0.0, np.pi]), st.sampled_from([-1.0, 1.0]),
                       st.floats(-9, -3) | st.just(0.0))


@settings(max_examples=100, derandomize=True)
@given(_angle, _near_lock, _angle)
def test_euler_near_gimbal_lock_gives_rotations_in_range(alpha, beta, lam):
    """Near beta = 0, pi the angles lie in [-pi, pi] and their matrix is orthonormal, det +1."""
    back = euler_xyx_from_matrix(matrix_from_euler_xyx([alpha, beta, lam]))
    assert np.all(np.abs(back) <= np.pi)
    R = matrix_from_euler_xyx(back)
    np.testing.assert_allclose(R @ R.T, np.eye(3), rtol=0, atol=8 * EPS)
    assert abs(np.linalg.det(R) - 1.0) <= 8 * EPS


@settings(max_examples=100, derandomize=True)
@example(0.7, 1.04e-8, -1.2)
@given(_angle, _near_lock, _angle)
def test_euler_round_trip_near_gimbal_lock(alpha, beta, lam):
    """Near beta = 0, pi: matrix -> angles -> matrix reproduces the matrix to ROUND_TRIP_TOL."""
    R = matrix_from_euler_xyx([alpha, beta, lam])
    err = np.abs(matrix_from_euler_xyx(euler_xyx_from_matrix(R)) - R).max()
    assert err <= ROUND_TRIP_TOL


@settings(max_examples=50, derandomize=True)
@given(_angle, st.sampled_from([0.0, np.pi]), _angle)
def test_euler_at_exact_gimbal_lock(alpha, beta, lam):
    """At beta = 0 (pi) exactly: lambda = 0, beta = 0 (pi), alpha = alpha + (-) lambda mod 2pi."""
    a, b, lam_out = euler_xyx_from_matrix(matrix_from_euler_xyx([alpha, beta, lam]))
    assert lam_out == 0.0 and b == beta
    want = alpha + lam if beta == 0.0 else alpha - lam
    assert abs((a - want + np.pi) % TWO_PI - np.pi) <= 32 * EPS


@settings(max_examples=150, derandomize=True)
@given(_angle, st.floats(-np.pi, np.pi).filter(lambda b: abs(np.sin(b)) >= 1e-3), _angle)
def test_euler_round_trip_away_from_gimbal_lock(alpha, beta, lam):
    """For all alpha, lambda and |sin beta| >= 1e-3 the round trip is exact to ROUND_TRIP_TOL."""
    R = matrix_from_euler_xyx([alpha, beta, lam])
    back = euler_xyx_from_matrix(R)
    assert np.all(np.abs(back) <= np.pi)
    assert np.abs(matrix_from_euler_xyx(back) - R).max() <= ROUND_TRIP_TOL

def _separated(draw, count, lo, width, gap):
    """count sorted points in (lo, lo + width), more than gap apart, also across the wrap."""
    w = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=count + 1, max_size=count + 1)))
    gaps = 1.01 * gap + (width - 1.01 * gap * (count + 1)) * (w + 0.1) / np.sum(w + 0.1)
    return lo + np.cumsum(gaps)[:count]


def _product(factor, roots, scale=1.0):
    """t -> scale prod_i factor(t - roots_i): a function with the given simple roots."""
    return lambda t: scale * np.prod(factor(np.asarray(t)[..., None] - roots), axis=-1)


@settings(max_examples=100, derandomize=True)
@given(st.data(), st.integers(1, 5), st.integers(40, 400), st.floats(-10, 10),
       st.floats(0.5, 10), st.floats(1e-3, 1e3) | st.floats(-1e3, -1e-3))
def test_polynomial_simple_roots_found_once(data, k, m, lo, width, lead):
    """Simple roots strictly between samples, > 3 spacings apart: each found once to 1e-12."""
    x = np.linspace(lo, lo + width, m)
    roots = _separated(data.draw, k, lo, width, 3 * width / (m - 1))
    poly = _product(lambda u: u, roots, lead)
    assume(np.all(poly(x) != 0))  # the promise is about roots between samples
    np.testing.assert_allclose(np.sort(sign_change_roots(poly, x)), roots, rtol=0, atol=1e-12)


@settings(max_examples=100, derandomize=True)
@given(st.data(), st.sampled_from([2, 4, 6]), st.integers(60, 300), st.floats(-np.pi, np.pi))
def test_periodic_trigonometric_roots_found_once(data, k, m, x0):
    """prod sin((t - r_i) / 2), 2pi-periodic for even k, on a wrapped grid: each root once."""
    x = x0 + TWO_PI * np.arange(m) / m
    roots = _separated(data.draw, k, 0.0, TWO_PI, 3 * TWO_PI / m)
    fn = _product(lambda u: np.sin(u / 2), roots)
    assume(np.all(fn(x) != 0))
    found = np.sort(sign_change_roots(fn, x, TWO_PI) % TWO_PI)
    assert found.size == k
    dist = np.abs((found[:, None] - roots[None, :] + np.pi) % TWO_PI - np.pi)
    assert np.all(dist.min(axis=0) <= 1e-12) and np.all(dist.min(axis=1) <= 1e-12)


@settings(max_examples=100, derandomize=True)
@given(st.integers(20, 200), st.floats(0.05, 0.95), st.floats(1e-3, 0.999))
def test_root_between_last_sample_and_domain_end(m, end, frac):
    """sqrt(end - x) - d, root end - d^2 inside the last defined cell: found once to 1e-12."""
    x = np.linspace(0.0, 1.0, m)
    last = x[x <= end].max()
    root = end - frac * (end - last)  # = end - d^2
    assume(last < root < end)
    d = np.sqrt(end - root)
    with np.errstate(invalid="ignore"):
        found = sign_change_roots(lambda t: np.sqrt(end - t) - d, x)
    np.testing.assert_allclose(found, [root], rtol=0, atol=1e-12)


@settings(max_examples=30, derandomize=True)
@given(st.integers(10, 200), st.data())
def test_root_on_a_sample_found_once(m, data):
    """A simple root exactly at an interior grid sample is reported once."""
    x = np.linspace(-1.0, 1.0, m)
    r = x[data.draw(st.integers(1, m - 2))]
    assert sign_change_roots(lambda t: t - r, x).size == 1

_names = st.text(string.ascii_letters + string.digits + "_", min_size=1, max_size=8).filter(
    lambda s: not s.endswith(("_bits", "_shape")) and s not in ("file", "allow_pickle"))
_dtypes = st.sampled_from([np.float64, np.float32, np.int64, np.int32, np.uint8, np.bool_])
_arrays = _dtypes.flatmap(lambda dt: hnp.arrays(
    dt, hnp.array_shapes(min_dims=1, max_dims=3, min_side=0, max_side=7)))


def assert_same(got, want):
    """Same keys and, per key, the same dtype, shape and values (NaN equal to NaN)."""
    assert got.keys() == want.keys()
    for k, w in want.items():
        assert got[k].dtype == w.dtype and got[k].shape == w.shape, k
        np.testing.assert_array_equal(got[k], w, strict=True)


@settings(max_examples=100, derandomize=True)
@given(st.dictionaries(_names, _arrays, max_size=5))
def test_npz_round_trip_bytes(arrays):
    """decode_npz(encode_npz(d)) == d: keys, dtypes, shapes, values (bool 3-D bit-packed)."""
    assert_same(decode_npz(encode_npz(arrays)), arrays)


@settings(max_examples=20, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # file rewritten per example
@given(arrays=st.dictionaries(_names, _arrays, min_size=1, max_size=3))
def test_npz_round_trip_file(tmp_path, arrays):
    """The encoded bytes written to a file decode from its path (str and Path) to the same d."""
    path = tmp_path / "a.npz"
    path.write_bytes(encode_npz(arrays))
    assert_same(decode_npz(path), arrays)
    assert_same(decode_npz(str(path)), arrays)


@settings(max_examples=10, derandomize=True)
@given(st.sampled_from(["file", "allow_pickle"]), _arrays)
def test_npz_round_trip_keyword_names(name, a):
    """Array names that are np.savez_compressed parameter names round-trip too."""
    assert_same(decode_npz(encode_npz({name: a})), {name: a})
