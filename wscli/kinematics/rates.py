"""Velocities and accelerations of every body of the S-PM from the terminal motion (paper
Sections 4-6: Eq. 29-38 for the actuators, Eq. 39-49 for the links).

A :class:`Configuration` holds the geometry of N configurations: every joint point, leg
direction and the S-PM Jacobian (Eq. 32). Given the terminal twist t2 = (v_o2, omega_2) in
{n10}, :func:`velocities` gives the actuator rates, the outer twist, and the velocity of every
body's mass centre and its angular velocity (Eq. 39-49). Given also the terminal acceleration
(a_o2, epsilon_2), :func:`accelerations` gives the same one derivative up.

The accelerations come from differentiating the joint constraints twice (the route of paper
Eq. 33-38), written here as vectors rather than the paper's H matrices:

* 3-RRS link j, |B_1j - C_1j|^2 = d2^2: d2 . (a_B - a_C) + |v_B - v_C|^2 = 0 with
  a_B = a_o1 + eps_1 x e + w_1 x (w_1 x e) and a_C = C' thetaddot + C'' thetadot^2;
  plane R_j . (B_1j - A_1j) = 0: R_j . a_B = 0.
* 3-SPR leg j in {n20}, |B_2j - A_2j| = r: rddot = delta . a_B + (|v_B|^2 - rdot^2) / r;
  revolute w_j . (B_2j - A_2j) = 0 with w_j = R2 R_j turning with the platform:
  w . a_B + (eps x w) . L + 2 (w x w) . v_B + (w x (w x w)) . L = 0 (omega x w etc.).
* Superposition (Eq. 37-38): a_o2 = a_o1 + eps_1 x p + w_1 x (w_1 x p) + 2 w_1 x u + a_rel,
  eps_2 = eps_1 + w_1 x w_rel + eps_rel, with p = o2 - o1 and (u, w_rel) the inner
  relative twist in {n10} components.

The constraint rows give the same split matrix K as the velocities (Eq. 30-31), with a
right-hand side of velocity-product terms; the actuation rows then give thetaddot and rddot.

Bodies (DESIGN.md s.9): outer platform (mass centre o1), chair (o2), RRS lower link j (the
midpoint of A_1j C_1j, turning about R_j through A_1j), RRS upper link j (the midpoint of
C_1j B_1j, turning about an axis parallel to R_j), SPR cylinder j (A_2j + r_l delta) and
piston j (B_2j - r_u delta), which turn together: omega_2 + s w_j (Eq. 45-46).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wscli.geometry import AXES, RADIAL, Machine
from wscli.kinematics.jacobians import SPMJacobian, spm_jacobian
from wscli.kinematics.mechanisms import elbow_points
from wscli.rotations import skew


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def _rot(R, v):
    """R (N, 3, 3) applied to vectors v (N, ..., 3)."""
    return np.einsum("nij,n...j->n...i", R, v)


@dataclass(frozen=True)
class Configuration:
    """Geometry of N configurations, every vector in {n10} (legs on axis 1, (N, 3, 3)).

    q (N, 6); o1, R1 outer platform; o2, R terminal; R20 the inner base's rotation;
    A1, C, B1 the RRS joints; dC, ddC the elbow's first and second derivatives in theta;
    axis the RRS revolute axes R_j (3, 3); A2, B2 the SPR joints; w the platform revolute axes
    R R_j; jac the S-PM Jacobian (Eq. 32).
    """

    q: np.ndarray
    o1: np.ndarray
    R1: np.ndarray
    o2: np.ndarray
    R: np.ndarray
    R20: np.ndarray
    A1: np.ndarray
    C: np.ndarray
    dC: np.ndarray
    ddC: np.ndarray
    B1: np.ndarray
    A2: np.ndarray
    B2: np.ndarray
    w: np.ndarray
    jac: SPMJacobian

    @property
    def axis(self) -> np.ndarray:
        return AXES

    @property
    def leg(self) -> np.ndarray:
        """(N, 3, 3) B_2j - A_2j."""
        return self.B2 - self.A2

    @classmethod
    def of(cls, m: Machine, q: np.ndarray, fk) -> Configuration:
        """From N actuator sets q (N, 6) and their forward kinematics (TerminalPoses, all
        assembled)."""
        q = np.asarray(q, dtype=float)
        o1, R1 = fk.outer.o, fk.outer.R
        o2l, R2 = fk.inner.o, fk.inner.R
        jac = spm_jacobian(m, q, o1, R1, o2l, R2)
        if m.inner_base_is_identity:
            R20, p20 = R1, o1
        else:
            R20 = R1 @ m.inner_base_rotation
            p20 = o1 + _rot(R1, np.broadcast_to(m.inner_base_offset, o1.shape))
        theta = q[:, :3]
        st, ct = np.sin(theta)[..., None], np.cos(theta)[..., None]
        d1 = m.d1[None, :, None]
        z = np.array([0.0, 0.0, 1.0])
        C = elbow_points(m, theta)
        return cls(
            q=q, o1=o1, R1=R1, o2=fk.o2, R=fk.R, R20=R20,
            A1=np.broadcast_to(m.E1 * RADIAL, C.shape),
            C=C,
            dC=d1 * (st * RADIAL + ct * z),
            ddC=d1 * (ct * RADIAL - st * z),
            B1=o1[:, None, :] + m.e1 * _rot(R1, np.broadcast_to(RADIAL, C.shape)),
            A2=p20[:, None, :] + m.E2 * _rot(R20, np.broadcast_to(RADIAL, C.shape)),
            B2=fk.o2[:, None, :] + m.e2 * _rot(fk.R, np.broadcast_to(RADIAL, C.shape)),
            w=_rot(fk.R, np.broadcast_to(AXES, C.shape)),
            jac=jac,
        )

    def take(self, rows) -> Configuration:
        """The configurations ``rows`` (an index or a mask)."""
        kw = {k: getattr(self, k)[rows] for k in self.__dataclass_fields__ if k != "jac"}
        j = self.jac
        jac = type(j)(j.J[rows], j.K[rows], type(j.outer)(j.outer.Phi_x[rows],
                                                           j.outer.Phi_q[rows]),
                      type(j.inner)(j.inner.Phi_x[rows], j.inner.Phi_q[rows]), j.T1[rows],
                      j.inner_base[rows], j.split[rows])
        return Configuration(**kw, jac=jac)


@dataclass(frozen=True)
class Motion:
    """Velocities (or accelerations) of N configurations, every vector in {n10}.

    qdot (N, 6) actuator rates [rad/s, m/s]; outer (N, 6) twist of {n11} at o1; chair (N, 6)
    twist of {n21} at o2; for each leg body (N, 3, 3) the mass centre's velocity and the
    angular velocity: rrs_lower_v/_w, rrs_upper_v/_w, spr_cylinder_v, spr_piston_v,
    spr_w (cylinder and piston turn together).
    """

    qdot: np.ndarray
    outer: np.ndarray
    chair: np.ndarray
    rrs_lower_v: np.ndarray
    rrs_lower_w: np.ndarray
    rrs_upper_v: np.ndarray
    rrs_upper_w: np.ndarray
    spr_cylinder_v: np.ndarray
    spr_piston_v: np.ndarray
    spr_w: np.ndarray


#: The axes the RRS links turn about: C' = a_j x (C - A) with a_j = z x u_j (+-R_j).
_LOWER_AXES = np.cross(np.array([0.0, 0.0, 1.0]), RADIAL)


@dataclass(frozen=True)
class _Scalars:
    """Per-configuration velocity products the accelerations reuse (N, 3) or (N, 3, 3)."""

    vB1: np.ndarray
    vC: np.ndarray
    upper_rate: np.ndarray
    vA2: np.ndarray
    vB2: np.ndarray
    delta_dot: np.ndarray
    spin: np.ndarray


def _legs_velocity(c: Configuration, m: Machine, t1, t2, qdot, com_l: float, com_u: float):
    """Leg bodies' velocities from the outer and terminal twists and the actuator rates."""
    v1, w1 = t1[:, None, :3], t1[:, None, 3:]
    v2, w2 = t2[:, None, :3], t2[:, None, 3:]
    thd = qdot[:, :3, None]
    vC = thd * c.dC
    vB1 = v1 + np.cross(w1, c.B1 - c.o1[:, None])
    d2v = c.B1 - c.C
    upper_rate = _dot(vB1 - vC, np.cross(_LOWER_AXES, d2v)) / _dot(d2v, d2v)
    vA2 = v1 + np.cross(w1, c.A2 - c.o1[:, None])
    vB2 = v2 + np.cross(w2, c.B2 - c.o2[:, None])
    L = c.leg
    r = np.linalg.norm(L, axis=-1, keepdims=True)
    delta = L / r
    rdot = _dot(delta, vB2 - vA2)[..., None]
    delta_dot = (vB2 - vA2 - rdot * delta) / r
    spin = _dot(np.cross(delta, delta_dot), c.w) - _dot(w2, c.w)
    spr_w = w2 + spin[..., None] * c.w
    parts = dict(
        rrs_lower_v=0.5 * vC, rrs_lower_w=thd * _LOWER_AXES,
        rrs_upper_v=0.5 * (vC + vB1), rrs_upper_w=upper_rate[..., None] * _LOWER_AXES,
        spr_cylinder_v=vA2 + com_l * delta_dot, spr_piston_v=vB2 - com_u * delta_dot,
        spr_w=spr_w)
    return parts, _Scalars(vB1, vC, upper_rate, vA2, vB2, delta_dot, spin)


def velocities(m: Machine, c: Configuration, t2: np.ndarray, com_l: float = 0.0,
               com_u: float = 0.0) -> Motion:
    """Velocities of every body for terminal twists t2 (N, 6) (Eq. 32, 39-49).

    com_l, com_u : the SPR mass-centre distances r_l2 (from A_2j) and r_u2 (from B_2j) [m].
    NaN where the Jacobian does not exist (a coupling singularity)."""
    return _velocities(m, c, t2, com_l, com_u)[0]


def _velocities(m, c, t2, com_l, com_u):
    t2 = np.asarray(t2, dtype=float)
    qdot = np.einsum("nij,nj->ni", c.jac.J, t2)
    t1 = np.einsum("nij,nj->ni", c.jac.T1, t2)
    parts, s = _legs_velocity(c, m, t1, t2, qdot, com_l, com_u)
    return Motion(qdot=qdot, outer=t1, chair=t2, **parts), s


def accelerations(m: Machine, c: Configuration, t2: np.ndarray, a2: np.ndarray,
                  com_l: float = 0.0, com_u: float = 0.0) -> tuple[Motion, Motion]:
    """Velocities and accelerations of every body for terminal twists t2 (N, 6) and terminal
    accelerations a2 = (a_o2, epsilon_2) (N, 6), both in {n10} (Eq. 33-38, 42, 44, 48c, 49c).

    returns (velocities, accelerations): in the second, ``qdot`` holds thetaddot and rddot,
    ``outer`` (a_o1, epsilon_1), ``chair`` a2, and the leg fields the mass centres'
    accelerations and the angular accelerations."""
    vel, s = _velocities(m, c, t2, com_l, com_u)
    a2 = np.asarray(a2, dtype=float)
    jac = c.jac
    t1 = vel.outer
    w1, w2 = t1[:, 3:], t2[:, 3:]
    N = len(a2)
    # 3-RRS: velocity-product terms of the actuation and constraint rows (Eq. 34a, 35).
    e = c.B1 - c.o1[:, None]
    cent1 = np.cross(w1[:, None], np.cross(w1[:, None], e))  # w1 x (w1 x e)
    d2v = c.B1 - c.C
    thd = vel.qdot[:, :3]
    eta_act1 = (_dot(s.vB1 - s.vC, s.vB1 - s.vC) + _dot(d2v, cent1)
                - thd ** 2 * _dot(d2v, c.ddC))
    eta_con1 = _dot(AXES, cent1)
    # Superposition: relative twist of {n21} on {n20} in {n10} components (Eq. 37-38).
    p = c.o2 - c.o1
    u = t2[:, :3] - t1[:, :3] - np.cross(w1, p)
    w_rel = w2 - w1
    coriolis = np.concatenate([np.cross(w1, np.cross(w1, p)) + 2.0 * np.cross(w1, u),
                               np.cross(w1, w_rel)], axis=1)
    # 3-SPR in {n10} components (the constraints are frame-invariant; Eq. 34b, 36).
    eB = c.B2 - c.o2[:, None]
    vBr = u[:, None] + np.cross(w_rel[:, None], eB)  # B_2j relative to {n20}
    wr = w_rel[:, None]
    L = c.leg
    r = np.linalg.norm(L, axis=-1)
    delta = L / r[..., None]
    rdot_rel = _dot(delta, vBr)
    cent2 = np.cross(wr, np.cross(wr, eB))
    eta_act2 = _dot(delta, cent2) + (_dot(vBr, vBr) - rdot_rel ** 2) / r
    # The platform axes w turn with {n21} relative to {n20} at w_rel.
    eta_con2 = (_dot(c.w, cent2) + 2.0 * _dot(np.cross(wr, c.w), vBr)
                + _dot(np.cross(wr, np.cross(wr, c.w)), L))
    inner_b = jac.inner_base
    Ad = np.tile(np.eye(6), (N, 1, 1))
    Ad[:, :3, 3:] = -skew(p)
    rhs = np.concatenate([-eta_con1, np.einsum("nij,nj->ni", inner_b[:, 3:],
                                                a2 - coriolis) + eta_con2], axis=1)
    K = np.where(jac.split[:, None, None], jac.K, np.eye(6))
    A1 = np.linalg.solve(K, rhs[..., None])[..., 0]
    A1[~jac.split] = np.nan
    thdd = (np.einsum("nij,nj->ni", jac.outer.Phi_x[:, :3], A1) + eta_act1) / jac.outer.Phi_q
    A_rel = a2 - np.einsum("nij,nj->ni", Ad, A1) - coriolis
    rdd = np.einsum("nij,nj->ni", inner_b[:, :3], A_rel) + eta_act2
    qdd = np.concatenate([thdd, rdd], axis=1)
    # Leg bodies (Eq. 42, 44, 48c, 49c).
    a1, eps1 = A1[:, None, :3], A1[:, None, 3:]
    a2v, eps2 = a2[:, None, :3], a2[:, None, 3:]
    aC = thdd[..., None] * c.dC + thd[..., None] ** 2 * c.ddC
    aB1 = a1 + np.cross(eps1, e) + cent1
    upper_acc = _dot(aB1 - aC, np.cross(_LOWER_AXES, d2v)) / _dot(d2v, d2v)
    eA = c.A2 - c.o1[:, None]
    aA2 = a1 + np.cross(eps1, eA) + np.cross(w1[:, None], np.cross(w1[:, None], eA))
    aB2 = a2v + np.cross(eps2, eB) + np.cross(w2[:, None], np.cross(w2[:, None], eB))
    Ldot, Lddot = s.vB2 - s.vA2, aB2 - aA2
    rdot = _dot(delta, Ldot)
    rddot = _dot(delta, Lddot) + (_dot(Ldot, Ldot) - rdot ** 2) / r
    delta_dd = (Lddot - rddot[..., None] * delta - 2.0 * rdot[..., None] * s.delta_dot) / r[
        ..., None]
    w2b = w2[:, None]
    w_dot = np.cross(w2b, c.w)
    spin_dot = (_dot(np.cross(delta, delta_dd), c.w) + _dot(np.cross(delta, s.delta_dot), w_dot)
                - _dot(eps2, c.w))
    acc = Motion(
        qdot=qdd, outer=A1, chair=a2,
        rrs_lower_v=0.5 * aC, rrs_lower_w=thdd[..., None] * _LOWER_AXES,
        rrs_upper_v=0.5 * (aC + aB1), rrs_upper_w=upper_acc[..., None] * _LOWER_AXES,
        spr_cylinder_v=aA2 + com_l * delta_dd, spr_piston_v=aB2 - com_u * delta_dd,
        spr_w=eps2 + spin_dot[..., None] * c.w + s.spin[..., None] * w_dot)
    return vel, acc

