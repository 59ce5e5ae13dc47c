"""Inverse dynamics of the S-PM by virtual work (paper Section 6, Eq. 50-51; DESIGN.md s.9).

Each body b has a mass centre c_b, mass m_b and an inertia diagonal I_b in its body frame.
Its demand is the wrench (f_b, n_b) = (m_b (a_b - g), I_b eps_b + omega_b x I_b omega_b) (Eq.
50, inertia in {n10} about the mass centre). For every motion the machine allows, with the
terminal twist t2 and the body velocities linear in it (:mod:`wscli.kinematics.rates`),

    Q . qdot(t2) = sum_b f_b . v_b(t2) + n_b . omega_b(t2) - F_o2 . v_o2 - T_o2 . omega_2,

and qdot = J t2 (Eq. 32), so J^T Q = P with P_k the right-hand side at the unit twist e_k
(Eq. 51b). Q holds the torques tau_j on theta_j1 [N m] and the forces F_j on r_2j [N],
positive when they drive the actuator up.

Body frames: outer platform {n11}; chair {n21}; RRS links x = +-R_j, z along the link
(A -> C, C -> B); SPR cylinder and piston x = R R_j (the platform revolute axis), z = delta.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wscli.geometry import Machine
from wscli.kinematics.rates import Configuration, Motion, accelerations, velocities

#: The bodies of DESIGN.md s.9, as named in the design file's ``dynamics`` section.
BODIES = ("outer_platform", "chair", "rrs_lower", "rrs_upper", "spr_cylinder", "spr_piston")


@dataclass(frozen=True)
class Body:
    mass: float  # [kg]
    inertia: np.ndarray  # (3,) diagonal about the mass centre in the body frame [kg m^2]


@dataclass(frozen=True)
class Bodies:
    """The masses of one design (a ``dynamics`` section in SI units)."""

    outer_platform: Body
    chair: Body
    rrs_lower: Body
    rrs_upper: Body
    spr_cylinder: Body
    spr_piston: Body
    cylinder_com: float  # r_l2: A_2j to the cylinder's mass centre [m]
    piston_com: float  # r_u2: the piston's mass centre to B_2j [m]
    gravity: float  # [m/s^2], along -z of {n10}

    @classmethod
    def from_section(cls, section) -> Bodies:
        def body(name):
            b = getattr(section, name)
            return Body(float(b.mass), np.array(b.inertia, dtype=float))

        return cls(*(body(n) for n in BODIES), float(section.spr_cylinder_com),
                   float(section.spr_piston_com), float(section.gravity))

    @property
    def g(self) -> np.ndarray:
        return np.array([0.0, 0.0, -self.gravity])


def _frame(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Rotations with columns x, y = z x x, z from unit z and x roughly perpendicular to it
    (x is made exactly so). (..., 3) -> (..., 3, 3)."""
    x = x - np.sum(x * z, axis=-1, keepdims=True) * z
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=-1)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@dataclass(frozen=True)
class Frames:
    """Body-frame rotations of N configurations: outer, chair (N, 3, 3); legs (N, 3, 3, 3)."""

    outer: np.ndarray
    chair: np.ndarray
    rrs_lower: np.ndarray
    rrs_upper: np.ndarray
    spr: np.ndarray

    @classmethod
    def of(cls, c: Configuration) -> Frames:
        axes = np.broadcast_to(c.axis, c.C.shape)
        delta = _unit(c.leg)
        return cls(c.R1, c.R, _frame(axes, _unit(c.C - c.A1)), _frame(axes, _unit(c.B1 - c.C)),
                   _frame(c.w, delta))


def _moment(F, diag, w, eps):
    """I eps + w x I w with I = F diag F^T (F (..., 3, 3), diag (3,))."""
    def inertia(v):
        local = np.einsum("...ji,...j->...i", F, v) * diag
        return np.einsum("...ij,...j->...i", F, local)

    return inertia(eps) + np.cross(w, inertia(w))


@dataclass(frozen=True)
class Wrenches:
    """Demand wrenches (force at the mass centre, moment) of every body, {n10}."""

    outer: tuple
    chair: tuple
    rrs_lower: tuple
    rrs_upper: tuple
    spr_cylinder: tuple
    spr_piston: tuple


def demand(b: Bodies, frames: Frames, vel: Motion, acc: Motion) -> Wrenches:
    """(f, n) = (m (a - g), I eps + w x I w) of every body (Eq. 50)."""
    g = b.g

    def wrench(body: Body, a, F, w, eps):
        return body.mass * (a - g), _moment(F, body.inertia, w, eps)

    return Wrenches(
        outer=wrench(b.outer_platform, acc.outer[:, :3], frames.outer, vel.outer[:, 3:],
                     acc.outer[:, 3:]),
        chair=wrench(b.chair, acc.chair[:, :3], frames.chair, vel.chair[:, 3:],
                     acc.chair[:, 3:]),
        rrs_lower=wrench(b.rrs_lower, acc.rrs_lower_v, frames.rrs_lower, vel.rrs_lower_w,
                         acc.rrs_lower_w),
        rrs_upper=wrench(b.rrs_upper, acc.rrs_upper_v, frames.rrs_upper, vel.rrs_upper_w,
                         acc.rrs_upper_w),
        spr_cylinder=wrench(b.spr_cylinder, acc.spr_cylinder_v, frames.spr, vel.spr_w,
                            acc.spr_w),
        spr_piston=wrench(b.spr_piston, acc.spr_piston_v, frames.spr, vel.spr_w, acc.spr_w),
    )


def _power(W: Wrenches, v: Motion) -> np.ndarray:
    """sum_b f_b . v_b + n_b . omega_b for the velocities v. (N,)."""
    def dot(a, b):
        return np.sum(a * b, axis=tuple(range(1, a.ndim)))

    return (dot(W.outer[0], v.outer[:, :3]) + dot(W.outer[1], v.outer[:, 3:])
            + dot(W.chair[0], v.chair[:, :3]) + dot(W.chair[1], v.chair[:, 3:])
            + dot(W.rrs_lower[0], v.rrs_lower_v) + dot(W.rrs_lower[1], v.rrs_lower_w)
            + dot(W.rrs_upper[0], v.rrs_upper_v) + dot(W.rrs_upper[1], v.rrs_upper_w)
            + dot(W.spr_cylinder[0], v.spr_cylinder_v) + dot(W.spr_cylinder[1], v.spr_w)
            + dot(W.spr_piston[0], v.spr_piston_v) + dot(W.spr_piston[1], v.spr_w))


def efforts_from_demand(m: Machine, b: Bodies, c: Configuration, W: Wrenches,
                        workload: np.ndarray) -> np.ndarray:
    """Actuator efforts Q (N, 6) that supply the demand W against the workload (N, 6) or (6,)
    = (F_o2, T_o2) on the chair at o2 in {n10} (Eq. 51b): J^T Q = P. NaN where J does not
    exist (a coupling singularity)."""
    N = len(c.q)
    rows = np.repeat(np.arange(N), 6)
    basis = np.tile(np.eye(6), (N, 1))
    unit = velocities(m, c.take(rows), basis, b.cylinder_com, b.piston_com)
    W6 = Wrenches(*((f[rows], n[rows]) for f, n in (W.outer, W.chair, W.rrs_lower,
                                                     W.rrs_upper, W.spr_cylinder,
                                                     W.spr_piston)))
    P = _power(W6, unit).reshape(N, 6) - np.broadcast_to(workload, (N, 6))
    J = c.jac.J
    ok = np.isfinite(J).all(axis=(1, 2))
    Q = np.full((N, 6), np.nan)
    Q[ok] = np.linalg.solve(np.swapaxes(J[ok], 1, 2), P[ok][..., None])[..., 0]
    return Q


@dataclass(frozen=True)
class Dynamics:
    """Inverse dynamics along N configurations: velocities, accelerations and efforts."""

    velocity: Motion
    acceleration: Motion
    efforts: np.ndarray  # (N, 6): torques [N m], forces [N]

    @property
    def power(self) -> np.ndarray:
        """(N, 6) power each actuator delivers [W]."""
        return self.efforts * self.velocity.qdot


def inverse_dynamics(m: Machine, b: Bodies, c: Configuration, t2: np.ndarray, a2: np.ndarray,
                     workload: np.ndarray) -> Dynamics:
    """Efforts for terminal twists t2 and accelerations a2 (N, 6) at N configurations with a
    workload (F_o2, T_o2) (6,) or (N, 6) (Eq. 39-51)."""
    vel, acc = accelerations(m, c, t2, a2, b.cylinder_com, b.piston_com)
    W = demand(b, Frames.of(c), vel, acc)
    return Dynamics(vel, acc, efforts_from_demand(m, b, c, W, workload))


def acceleration_map(m: Machine, b: Bodies, c: Configuration, workload: np.ndarray):
    """At rest: the static efforts G (N, 6) and the efforts per unit terminal acceleration
    M (N, 6, 6), Q = G + M a2 (efforts are affine in a2 at zero velocity)."""
    N = len(c.q)
    rows = np.repeat(np.arange(N), 7)
    a2 = np.tile(np.concatenate([np.zeros((1, 6)), np.eye(6)]), (N, 1))
    d = inverse_dynamics(m, b, c.take(rows), np.zeros((7 * N, 6)), a2,
                         np.repeat(np.broadcast_to(workload, (N, 6)), 7, axis=0))
    Q = d.efforts.reshape(N, 7, 6)
    G = Q[:, 0]
    M = np.swapaxes(Q[:, 1:] - G[:, None], 1, 2)  # M[:, i, k] = dQ_i / d a2_k
    return G, M
