import numpy as np

from wscli.kinematics.roots import sign_change_roots


def _half_defined(x):
    """sqrt(1 - x) - 1e-3: defined for x <= 1 only, with a root 1e-6 before that end."""
    with np.errstate(invalid="ignore"):
        return np.sqrt(1.0 - x) - 1e-3


def test_root_between_the_last_sample_and_the_end_of_the_domain():
    x = np.linspace(0.0, 2.0, 201)  # spacing 0.01: the root is far inside one cell
    roots = sign_change_roots(_half_defined, x)
    np.testing.assert_allclose(roots, [1.0 - 1e-6], atol=1e-12)


def test_periodic_grid_finds_every_root_once():
    x = np.linspace(0.0, 2 * np.pi, 100, endpoint=False)
    roots = np.sort(sign_change_roots(lambda t: np.sin(3 * t + 0.1), x, 2 * np.pi) % (2 * np.pi))
    expected = np.sort(((np.arange(6) * np.pi - 0.1) / 3) % (2 * np.pi))
    np.testing.assert_allclose(roots, expected, atol=1e-12)
