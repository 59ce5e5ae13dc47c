"""The machine in SI units, and the fixed frames of DESIGN.md section 1 (Eq. 2, 3a, 3b)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wscli.config import Design

#: Leg angles phi_j of legs j = 1, 2, 3 [rad] (Eq. 3a).
PHI = np.deg2rad([-30.0, 90.0, 210.0])
#: Radial unit vectors u_j = (cos phi_j, sin phi_j, 0), one per row.
RADIAL = np.stack([np.cos(PHI), np.sin(PHI), np.zeros(3)], axis=1)
#: Revolute axes R_j (Eq. 2), one per row; R_j is tangent to the circle at A_j, so R_j . u_j = 0.
AXES = np.array([[0.5, 0.5 * np.sqrt(3.0), 0.0], [1.0, 0.0, 0.0], [-0.5, 0.5 * np.sqrt(3.0), 0.0]])
Z_AXIS = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Machine:
    """A design in SI units: every length in metres, every angle in radians."""

    name: str
    E1: float
    e1: float
    E2: float
    e2: float
    d1: float
    d2: float
    theta_limits: tuple[float, float]
    r_limits: tuple[float, float]
    home_theta: np.ndarray  # (3,) [rad]
    home_r: np.ndarray  # (3,) [m]
    mounting: str  # "below": the inner platform hangs below {n20}; "above"

    @classmethod
    def from_design(cls, design: Design) -> Machine:
        g = design.geometry
        return cls(
            name=design.name,
            E1=g.E1,
            e1=g.e1,
            E2=g.E2,
            e2=g.e2,
            d1=g.d1,
            d2=g.d2,
            theta_limits=tuple(np.deg2rad(design.limits.theta_deg)),
            r_limits=tuple(design.limits.r),
            home_theta=np.deg2rad(np.array(design.home.theta_deg)),
            home_r=np.array(design.home.r, dtype=float),
            mounting=design.mounting,
        )

    @property
    def home(self) -> np.ndarray:
        """(6,) home actuator set (theta_1..3 [rad], r_1..3 [m])."""
        return np.concatenate([self.home_theta, self.home_r])

    @property
    def lower(self) -> np.ndarray:
        """(6,) lower actuator limits."""
        return np.array([self.theta_limits[0]] * 3 + [self.r_limits[0]] * 3)

    @property
    def upper(self) -> np.ndarray:
        """(6,) upper actuator limits."""
        return np.array([self.theta_limits[1]] * 3 + [self.r_limits[1]] * 3)

    @property
    def shared_joints(self) -> bool:
        """True when A_2j and B_1j coincide (E2 == e1), as in the paper's design."""
        return bool(np.isclose(self.E2, self.e1, rtol=0.0, atol=1e-12))
