"""Jacobians of each mechanism and of the S-PM (paper Section 4, Eq. 22-32; DESIGN.md s. 5).

Twists are (v, omega): v the velocity of the platform origin, omega the angular velocity, both
in the frame the pose is given in. For each mechanism, differentiating its joint constraints
gives ``Phi_x t = Phi_q qdot`` on the three actuation rows and ``Phi_x t = 0`` on the three
constraint rows:

* 3-RRS, actuation (Eq. 26a): ``d2_j . (v + omega x e_j) = (dC_j/dtheta_j . d2_j) thetadot_j``,
  with d2_j = B_1j - C_1j and e_j = B_1j - o1; constraint (Eq. 22): a force along R_j
  through B_1j, ``R_j . (v + omega x e_j) = 0``.
* 3-SPR, actuation (Eq. 27b): ``delta_j . (v + omega x e_j) = rdot_j``, delta_j the unit leg
  vector and e_j = B_2j - o2; constraint (Eq. 24): a force along the revolute axis R2 R_j
  through the spherical joint A_2j.

``Phi_q`` singular (a zero on its diagonal: an RRS leg stretched or folded) is an inverse,
type I singularity; ``Phi_x`` singular is a direct, type II or constraint singularity.
The S-PM's inverse Jacobian (Eq. 32) splits the terminal twist into an outer twist, which
satisfies the outer constraints, and an inner relative twist, which satisfies the inner ones;
that split fails, even with neither module singular, where the two 3-D motion spaces become
dependent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wscli.geometry import AXES, RADIAL, Z_AXIS, Machine, turned_rows
from wscli.kinematics.mechanisms import elbow_points
from wscli.rotations import skew


@dataclass(frozen=True)
class MechanismJacobians:
    """Phi_x : (N, 6, 6), rows = 3 actuation then 3 constraint; Phi_q : (N, 3) its diagonal."""

    Phi_x: np.ndarray
    Phi_q: np.ndarray


def _rows(direction: np.ndarray, arm: np.ndarray) -> np.ndarray:
    """Rows [f, arm x f] of a force f acting at arm from the origin. (N, 3, 3) x2 -> (N, 3, 6)."""
    return np.concatenate([direction, np.cross(arm, direction)], axis=-1)


def outer_jacobians(m: Machine, theta: np.ndarray, o1: np.ndarray, R1: np.ndarray):
    """Constraint Jacobians of the 3-RRS at N poses (Eq. 22, 26a). Twist of {n11} at o1."""
    e = m.e1 * turned_rows(R1, RADIAL)  # B_1j - o1
    d2 = o1[:, None, :] + e - elbow_points(m, theta)
    st, ct = np.sin(theta), np.cos(theta)
    dC = m.d1[:, None] * (st[..., None] * RADIAL + ct[..., None] * Z_AXIS)  # dC_1j/dtheta_j
    Phi_x = np.concatenate([_rows(d2, e), _rows(np.broadcast_to(AXES, e.shape), e)], axis=1)
    return MechanismJacobians(Phi_x, np.sum(dC * d2, axis=-1))


def inner_jacobians(m: Machine, r: np.ndarray, o2l: np.ndarray, R2: np.ndarray):
    """Constraint Jacobians of the 3-SPR at N poses in {n20} (Eq. 24, 27b). Twist at o2."""
    e = m.e2 * turned_rows(R2, RADIAL)  # B_2j - o2
    leg = o2l[:, None, :] + e - m.E2 * RADIAL  # B_2j - A_2j
    delta = leg / np.linalg.norm(leg, axis=-1, keepdims=True)
    w = turned_rows(R2, AXES)
    arm_A = m.E2 * RADIAL - o2l[:, None, :]  # A_2j - o2
    Phi_x = np.concatenate([_rows(delta, e), _rows(w, arm_A)], axis=1)
    return MechanismJacobians(Phi_x, np.ones(np.shape(r)))


def _in_base(jac: MechanismJacobians, R20: np.ndarray) -> np.ndarray:
    """Inner rows for twists expressed in {n10}: rotate both halves of each row by the
    rotation R20 = R1 Q of {n20} in {n10}."""
    f, moment = jac.Phi_x[..., :3], jac.Phi_x[..., 3:]
    Rt = np.swapaxes(R20, 1, 2)
    return np.concatenate([f @ Rt, moment @ Rt], axis=-1)


@dataclass(frozen=True)
class SPMJacobian:
    """The S-PM inverse Jacobian and what it is built from, for N poses.

    J : (N, 6, 6), qdot = J t2 with t2 the terminal twist at o2 in {n10} (Eq. 32)
    K : (N, 6, 6), the split matrix [outer constraints; inner constraints carried to o2]
    outer, inner : per-mechanism Jacobians (inner in {n20})
    T1 : (N, 6, 6), the outer twist at o1 in {n10} from the terminal one, t1 = T1 t2
    inner_base : (N, 6, 6), the inner rows for twists in {n10} at o2 (actuation, constraint)
    split : (N,) bool, where K is regular (J, T1 NaN elsewhere)
    """

    J: np.ndarray
    K: np.ndarray
    outer: MechanismJacobians
    inner: MechanismJacobians
    T1: np.ndarray
    inner_base: np.ndarray
    split: np.ndarray


def condition_below(M: np.ndarray, limit: float) -> np.ndarray:
    """(N,) np.linalg.cond(M) < limit for (N, n, n) finite matrices, the same booleans at a
    third of the time: the Frobenius norms bound the 2-norm condition number, kappa <=
    |M|_F |M^-1|_F <= n kappa, so only the matrices whose bound falls between limit / 2 and
    2 n limit (a factor 2 either side for the rounding of an inverse that ill-conditioned)
    need their singular values. An exactly singular matrix (LAPACK refuses its inverse)
    sends the whole stack to the singular values."""
    M = np.asarray(M, dtype=float)
    if not len(M):
        return np.zeros(0, dtype=bool)
    try:
        inv = np.linalg.inv(M)
    except np.linalg.LinAlgError:
        return np.linalg.cond(M) < limit
    bound = np.linalg.norm(M, axis=(1, 2)) * np.linalg.norm(inv, axis=(1, 2))
    out = bound < 0.5 * limit
    unsure = ~out & ~(bound > 2.0 * M.shape[-1] * limit)  # (a NaN bound is unsure)
    out[unsure] = np.linalg.cond(M[unsure]) < limit
    return out


def spm_jacobian(m: Machine, q: np.ndarray, o1, R1, o2l, R2) -> SPMJacobian:
    """Inverse Jacobian of the S-PM (Eq. 29-32) from the poses of both mechanisms (the inner
    one in {n20}, which the inner base pose carries into {n11}).

    t2 = Ad t1 + t_rel: the outer twist t1 (at o1) carried to o2 plus the inner relative twist.
    J_beta1 t1 = 0 and J_beta2 t_rel = 0 give K t1 = [0; J_beta2 t2]; then
    thetadot = Phi_q1^-1 A1 t1 and rdot = A2 t_rel.
    """
    outer = outer_jacobians(m, q[:, :3], o1, R1)
    inner = inner_jacobians(m, q[:, 3:], o2l, R2)
    if m.inner_base_is_identity:
        R20, o2_platform = R1, o2l
    else:  # {n20} sits at (t, Q) in {n11}
        Q = m.inner_base_rotation
        R20, o2_platform = R1 @ Q, m.inner_base_offset + o2l @ Q.T
    inner_b = _in_base(inner, R20)  # rows for twists in {n10} at o2
    arm = np.einsum("nij,nj->ni", R1, o2_platform)  # o2 - o1
    N = len(q)
    Ad = np.tile(np.eye(6), (N, 1, 1))
    Ad[:, :3, 3:] = -skew(arm)
    K = np.concatenate([outer.Phi_x[:, 3:], inner_b[:, 3:] @ Ad], axis=1)
    rhs = np.concatenate([np.zeros((N, 3, 6)), inner_b[:, 3:]], axis=1)
    # Where K is singular (the home pose is: both modules translate along z there and
    # neither can yaw) the split does not exist and J is NaN.
    split = np.isfinite(K).all(axis=(1, 2))
    split[split] = condition_below(K[split], 1e12)
    K_safe = np.where(split[:, None, None], K, np.eye(6))
    with np.errstate(divide="ignore", invalid="ignore"):
        T1 = np.linalg.solve(K_safe, rhs)  # t1 = T1 t2
        J_theta = (outer.Phi_x[:, :3] @ T1) / outer.Phi_q[..., None]
    J_r = inner_b[:, :3] @ (np.eye(6) - Ad @ T1)
    J = np.where(split[:, None, None], np.concatenate([J_theta, J_r], axis=1), np.nan)
    T1 = np.where(split[:, None, None], T1, np.nan)
    return SPMJacobian(J, K, outer, inner, T1, inner_b, split)


def inverse_conditioning(reciprocal: np.ndarray, length: float) -> np.ndarray:
    """1/kappa of Phi_x-like matrices made dimensionless: moment columns divided by a
    characteristic length, rows normalised. 0 at a singularity, 1 at best. (N, 6, 6) -> (N,)."""
    A = np.array(reciprocal, dtype=float)
    A[..., 3:] /= length
    A /= np.linalg.norm(A, axis=-1, keepdims=True)
    out = np.full(A.shape[:-2], np.nan)
    finite = np.isfinite(A).all(axis=(-2, -1))  # samples that do not assemble stay NaN
    sv = np.linalg.svd(A[finite], compute_uv=False)
    out[finite] = sv[..., -1] / sv[..., 0]
    return out


def conditioning(m: Machine, jac: SPMJacobian, length: float) -> np.ndarray:
    """1/kappa of the dimensionless inverse Jacobian diag(d1 I, I) J diag(I, I / L); 0 where J
    does not exist (a coupling singularity). (N,) in [0, 1]."""
    J = np.array(jac.J, dtype=float)
    J[:, :3] *= m.d1[:, None]
    J[:, :, 3:] /= length
    out = np.zeros(len(J))
    ok = np.isfinite(J).all(axis=(1, 2))
    sv = np.linalg.svd(J[ok], compute_uv=False)
    out[ok] = sv[:, -1] / sv[:, 0]
    return out


#: The four indicators of :class:`Singularity` in words, as the tool names the nearest kind
#: of singularity where a motion stops (the outer 3-RRS's type II is its fold).
SINGULARITY_KINDS = {
    "outer_inverse": "type I (an RRS leg stretched or folded)",
    "outer_direct": "the fold (type II of the outer 3-RRS)",
    "inner_direct": "type II of the inner 3-SPR",
    "coupling": "coupling (the split of the terminal twist between the two modules)",
}


def nearest_kind(ind: Singularity, k: int) -> tuple[str, float]:
    """The indicator smallest at sample k: (its name, its value)."""
    values = {name: float(getattr(ind, name)[k]) for name in SINGULARITY_KINDS}
    name = min(values, key=values.get)
    return name, values[name]


@dataclass(frozen=True)
class Singularity:
    """Singularity indicators in [0, 1], each zero exactly at its kind of singularity. (N,) each.

    outer_inverse : type I of the 3-RRS, min_j |sin| of the angle between d1 and d2
    outer_direct : type II/constraint of the 3-RRS, 1/kappa of its dimensionless Phi_x
    inner_direct : type II/constraint of the 3-SPR, likewise (a 3-SPR with r > 0 has no
        type I singularity: its Phi_q is the identity)
    coupling : the split of the terminal twist, 1/kappa of the dimensionless K
    """

    outer_inverse: np.ndarray
    outer_direct: np.ndarray
    inner_direct: np.ndarray
    coupling: np.ndarray


def leg_indicator(m: Machine, Phi_q: np.ndarray) -> np.ndarray:
    """Type I indicator of the 3-RRS: min_j |sin| of the angle between d1 and d2 (0 with a leg
    stretched or folded). Phi_q : (N, 3) -> (N,)."""
    return np.min(np.abs(Phi_q) / (m.d1 * m.d2), axis=1)


def singularity(m: Machine, jac: SPMJacobian, length: float) -> Singularity:
    """Indicators from an :class:`SPMJacobian`; ``length`` makes moments comparable [m]."""
    return Singularity(
        outer_inverse=leg_indicator(m, jac.outer.Phi_q),
        outer_direct=inverse_conditioning(jac.outer.Phi_x, length),
        inner_direct=inverse_conditioning(jac.inner.Phi_x, length),
        coupling=inverse_conditioning(jac.K, length),
    )
