"""The machine in SI units, and the fixed frames of DESIGN.md section 1 (Eq. 2, 3a, 3b)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wscli.config import Design, per_leg

#: Leg angles phi_j of legs j = 1, 2, 3 [rad] (Eq. 3a).
PHI = np.deg2rad([-30.0, 90.0, 210.0])
#: Radial unit vectors u_j = (cos phi_j, sin phi_j, 0), one per row.
RADIAL = np.stack([np.cos(PHI), np.sin(PHI), np.zeros(3)], axis=1)
#: Revolute axes R_j (Eq. 2), one per row; R_j is tangent to the circle at A_j, so R_j . u_j = 0.
AXES = np.array([[0.5, 0.5 * np.sqrt(3.0), 0.0], [1.0, 0.0, 0.0], [-0.5, 0.5 * np.sqrt(3.0), 0.0]])
Z_AXIS = np.array([0.0, 0.0, 1.0])


def turned_rows(R: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Every row of V (J, 3) turned by every rotation of R (..., 3, 3): (..., J, 3), out[..., j]
    = R V_j, as ``np.einsum("nik,jk->nji", R, V)``. One matrix product over all of R's rows,
    then a transposed view: 10 to 25 times faster than that einsum on 10^3 to 10^5 rotations
    (numpy 2.4), the same to rounding (a test checks it)."""
    R = np.asarray(R, dtype=float)
    out = (R.reshape(-1, 3) @ np.asarray(V, dtype=float).T).reshape(*R.shape[:-1], len(V))
    return np.swapaxes(out, -1, -2)


def lengths(v: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """Euclidean lengths of 3-vectors (..., 3): (...,), or (..., 1) with ``keepdims``. The
    same numbers as ``np.linalg.norm(v, axis=-1)``, bit for bit (the same products, summed in
    the same order), in a fifth of its time: numpy reduces an axis of three slowly."""
    out = np.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2 + v[..., 2] ** 2)
    return out[..., None] if keepdims else out


def box_of(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of points (N, d): each column's min and max, taken column by column: numpy's
    min along axis 0 of N rows of three is 10 times slower (0.1 s on 3M points)."""
    points = np.asarray(points)
    return (np.array([points[:, k].min() for k in range(points.shape[1])]),
            np.array([points[:, k].max() for k in range(points.shape[1])]))


def _legs(value) -> np.ndarray:
    return np.array(value, dtype=float) * np.ones(3)


@dataclass(frozen=True)
class Machine:
    """A design in SI units: every length in metres, every angle in radians. Per-leg values
    are (3,) arrays, legs 1, 2, 3 (equal entries where the design gives one value)."""

    name: str
    E1: float
    e1: float
    E2: float
    e2: float
    d1: np.ndarray  # (3,) lower RRS links
    d2: np.ndarray  # (3,) upper RRS links
    theta_limits: tuple[np.ndarray, np.ndarray]  # (3,) lower, (3,) upper [rad]
    r_limits: tuple[np.ndarray, np.ndarray]  # (3,) lower, (3,) upper [m]
    home_theta: np.ndarray  # (3,) [rad]
    home_r: np.ndarray  # (3,) [m]
    mounting: str  # "below": the inner platform hangs below {n20}; "above"
    inner_offset: float = 0.0  # {n20} in {n11}: along z [m] ...
    inner_twist: float = 0.0  # ... and turned about z [rad]

    def __post_init__(self):
        # Per-leg values always as (3,) float arrays, whatever a caller passes.
        for name in ("d1", "d2", "home_theta", "home_r"):
            object.__setattr__(self, name, _legs(getattr(self, name)))
        for name in ("theta_limits", "r_limits"):
            lo, hi = getattr(self, name)
            object.__setattr__(self, name, (_legs(lo), _legs(hi)))

    @classmethod
    def from_design(cls, design: Design) -> Machine:
        g, lim = design.geometry, design.limits
        base = g.inner_base
        theta, r = np.array(per_leg(lim.theta_deg)), np.array(per_leg(lim.r))
        return cls(
            name=design.name,
            E1=g.E1,
            e1=g.e1,
            E2=g.E2,
            e2=g.e2,
            d1=per_leg(g.d1),
            d2=per_leg(g.d2),
            theta_limits=(np.deg2rad(theta[:, 0]), np.deg2rad(theta[:, 1])),
            r_limits=(r[:, 0], r[:, 1]),
            home_theta=np.deg2rad(np.array(design.home.theta_deg)),
            home_r=np.array(design.home.r, dtype=float),
            mounting=design.mounting,
            inner_offset=0.0 if base is None else float(base.offset_z),
            inner_twist=0.0 if base is None else float(np.deg2rad(base.twist_deg)),
        )

    @property
    def home(self) -> np.ndarray:
        """(6,) home actuator set (theta_1..3 [rad], r_1..3 [m])."""
        return np.concatenate([self.home_theta, self.home_r])

    @property
    def lower(self) -> np.ndarray:
        """(6,) lower actuator limits."""
        return np.concatenate([self.theta_limits[0], self.r_limits[0]])

    @property
    def upper(self) -> np.ndarray:
        """(6,) upper actuator limits."""
        return np.concatenate([self.theta_limits[1], self.r_limits[1]])

    @property
    def inner_base_offset(self) -> np.ndarray:
        """(3,) origin of {n20} in {n11} [m]."""
        return np.array([0.0, 0.0, self.inner_offset])

    @property
    def inner_base_rotation(self) -> np.ndarray:
        """(3, 3) rotation of {n20} in {n11}: Rz(twist)."""
        c, s = np.cos(self.inner_twist), np.sin(self.inner_twist)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @property
    def inner_base_is_identity(self) -> bool:
        """{n20} = {n11}, as in the paper (Eq. 4b)."""
        return self.inner_offset == 0.0 and self.inner_twist == 0.0

    @property
    def shared_joints(self) -> bool:
        """True when A_2j and B_1j coincide (E2 == e1 and {n20} = {n11}), as in the paper's
        design: the inverse kinematics of paper Section 3.1 applies."""
        return bool(np.isclose(self.E2, self.e1, rtol=0.0, atol=1e-12)
                    and self.inner_base_is_identity)

    @property
    def equal_legs(self) -> bool:
        """Every leg has the same links, limits and home values (three-fold symmetry)."""
        per = [self.d1, self.d2, *self.theta_limits, *self.r_limits, self.home_theta,
               self.home_r]
        return all(np.all(v == v[0]) for v in per)

    @property
    def mirror_legs(self) -> bool:
        """Legs 1 and 3 are alike and the inner base is not twisted (or turned by 180 deg),
        so mirroring x -> -x (the plane through leg 2) maps the machine onto itself."""
        per = [self.d1, self.d2, *self.theta_limits, *self.r_limits, self.home_theta,
               self.home_r]
        twist = abs(np.sin(self.inner_twist)) < 1e-12
        return twist and all(v[0] == v[2] for v in per)
