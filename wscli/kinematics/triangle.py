"""The kernel both forward kinematics share (DESIGN.md section 5).

Three points P_j, each on a known circle in leg plane j (three planes through the z axis,
120 degrees apart), form an equilateral triangle of side s. In plane j a point has radial
coordinate rho_j and height z_j, and because the planes are 120 degrees apart

    |P_i - P_j|^2 = rho_i^2 + rho_j^2 + rho_i rho_j + (z_i - z_j)^2 = s^2.

Point j sits at angle psi_j on circle j: ``(rho_j, z_j) = c_j(q_j) + R_j(q_j) (cos, sin)``,
where the circle centre c_j and radius R_j depend on actuator j alone. The equations are
ordered by the pairs (1, 2), (2, 3), (3, 1), so the Jacobian in psi is cyclic and sparse,
``[[a0, b0, 0], [0, a1, b1], [b2, 0, a2]]`` with determinant ``a0 a1 a2 + b0 b1 b2``, and
every solve is closed form.

Layout: arrays here are leg-major, shape (3, N), so that the partner of every point is a
contiguous row. A point's state is its unit vector (cos psi, sin psi); Newton rotates it by
its step, so the inner loop needs no trigonometric function.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from wscli.kinematics.roots import sign_change_roots
from wscli.tolerances import TOL

_NEXT = np.array([1, 2, 0])  # pair k joins point k and point _NEXT[k]


@dataclass(frozen=True)
class Circles:
    """Circle j of each sample and its rate of change with actuator j; all (3, N) [m].

    cr, cz : centre (rho, z) in the leg plane; R : radius; dcr, dcz, dR : d/dq_j of each.
    """

    cr: np.ndarray
    cz: np.ndarray
    R: np.ndarray
    dcr: np.ndarray
    dcz: np.ndarray
    dR: np.ndarray

    def take(self, idx: np.ndarray) -> Circles:
        """The circles of samples idx."""
        return Circles(*(x[:, idx] for x in (self.cr, self.cz, self.R, self.dcr, self.dcz,
                                              self.dR)))


class CircleFamily(Protocol):
    """How actuator values set the three circles of one mechanism."""

    side: float  # side s of the triangle [m]

    def circles(self, q: np.ndarray) -> Circles:
        """q : (3, N) actuator values -> the circles they put the points on."""
        ...


def points(c: np.ndarray, s: np.ndarray, circ: Circles) -> tuple[np.ndarray, np.ndarray]:
    """(rho, z) of the points with unit vectors (c, s) on their circles, each (3, N) [m]."""
    return circ.cr + circ.R * c, circ.cz + circ.R * s


def residual(rho: np.ndarray, z: np.ndarray, side: float) -> np.ndarray:
    """|P_k - P_next(k)|^2 - s^2 for the pairs (1,2), (2,3), (3,1). (3, N) [m^2]."""
    rn, dz = rho[_NEXT], z - z[_NEXT]
    return rho * rho + rn * rn + rho * rn + dz * dz - side * side


def _partials(rho, z, drho, dz):
    """Partials of pair k's equation by the parameter of point k (a) and of next(k) (b)."""
    rn, zz = rho[_NEXT], 2.0 * (z - z[_NEXT])
    a = (2.0 * rho + rn) * drho + zz * dz
    b = (2.0 * rn + rho) * drho[_NEXT] - zz * dz[_NEXT]
    return a, b


def jacobian_psi(c, s, circ: Circles, rho, z) -> tuple[np.ndarray, np.ndarray]:
    """dF/dpsi as the diagonals (a, b) of the cyclic matrix, each (3, N) [m^2/rad]."""
    return _partials(rho, z, -circ.R * s, circ.R * c)


def jacobian_q(c, s, circ: Circles, rho, z) -> tuple[np.ndarray, np.ndarray]:
    """dF/dq at fixed psi (point j moves with its circle as q_j changes), as (a, b)."""
    return _partials(rho, z, circ.dcr + circ.dR * c, circ.dcz + circ.dR * s)


def cyclic_det(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Determinant of [[a0, b0, 0], [0, a1, b1], [b2, 0, a2]]. (N,)."""
    return a[0] * a[1] * a[2] + b[0] * b[1] * b[2]


def cyclic_solve(a: np.ndarray, b: np.ndarray, f: np.ndarray) -> np.ndarray:
    """x with M x = f for the cyclic matrix M, by its adjugate. (3, N)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    f0, f1, f2 = f
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_det = 1.0 / (a0 * a1 * a2 + b0 * b1 * b2)
        return np.stack([
            (a1 * a2 * f0 - b0 * a2 * f1 + b0 * b1 * f2) * inv_det,
            (b1 * b2 * f0 + a0 * a2 * f1 - a0 * b1 * f2) * inv_det,
            (b0 * b2 * f1 - a1 * b2 * f0 + a0 * a1 * f2) * inv_det,
        ])


def cyclic_matvec(a: np.ndarray, b: np.ndarray, x: np.ndarray) -> np.ndarray:
    """M x for the cyclic matrix M. (3, N)."""
    return a * x + b * x[_NEXT]


def tangent(c, s, circ: Circles) -> np.ndarray:
    """dpsi/dq = -F_psi^-1 F_q (implicit function). (3, 3, N), [i, k] = dpsi_i / dq_k."""
    rho, z = points(c, s, circ)
    a, b = jacobian_psi(c, s, circ, rho, z)
    aq, bq = jacobian_q(c, s, circ, rho, z)
    eye = np.eye(3)[:, :, None] * np.ones_like(c)[None]
    return np.stack([-cyclic_solve(a, b, cyclic_matvec(aq, bq, eye[:, k])) for k in range(3)],
                    axis=1)


def rotate(c: np.ndarray, s: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (c, s) turned by about delta [rad] and renormalised.

    The turn is first order, atan(delta) instead of delta: exact enough for Newton, whose
    steps shrink quadratically (a 1e-4 rad step is off by 3e-13 rad, which the next step
    removes), and never more than delta, so a large step is damped, not wrong.
    """
    cn = c - s * delta
    sn = s + c * delta
    norm = 1.0 / np.sqrt(cn * cn + sn * sn)
    return cn * norm, sn * norm


def newton(c, s, circ: Circles, side: float, iterations: int = TOL.newton_iterations,
           _start: int = 0):
    """Newton's method on the three triangle equations from unit vectors (c, s).

    A sample has converged when every pair residual is below TOL.residual_m2 s^2, or when a
    step after the first is below TOL.newton_step_rad (then settled without another
    evaluation; callers verify poses against the joint constraints). Once most samples have
    converged the rest continue on their own, so a few slow ones do not make the whole batch
    iterate. ``_start`` is the iteration a continuation begins at.
    returns (c, s, converged (N,) bool, det (N,) of dF/dpsi at the last evaluation)
    """
    tol = TOL.residual_m2 * side * side
    for it in range(_start, iterations + 1):
        rho, z = points(c, s, circ)
        f = residual(rho, z, side)
        a, b = jacobian_psi(c, s, circ, rho, z)
        converged = np.max(np.abs(f), axis=0) < tol
        if it == iterations or converged.all():
            break
        if it > _start and 2 * np.count_nonzero(converged) > converged.size:
            return _finish(c, s, circ, side, iterations, it, converged, cyclic_det(a, b),
                           np.flatnonzero(~converged))
        step = cyclic_solve(a, b, f)
        # A step over half a radian is no Newton step any more: damp it; the caller judges.
        big = np.max(np.abs(step), axis=0)
        big[~np.isfinite(big)] = np.inf
        with np.errstate(divide="ignore"):
            step *= np.where(big > TOL.max_newton_step_rad, TOL.max_newton_step_rad / big, 1.0)
        step[~np.isfinite(step)] = 0.0
        c, s = rotate(c, s, -step)
        if it > 0:
            settled = converged | (big < TOL.newton_step_rad)
            if settled.any():
                return _finish(c, s, circ, side, iterations, it + 1,
                               settled & np.isfinite(c).all(axis=0), cyclic_det(a, b),
                               np.flatnonzero(~settled))
    return c, s, converged & np.isfinite(c).all(axis=0), cyclic_det(a, b)


def _finish(c, s, circ, side, iterations, start, converged, det, rest):
    """Newton for the samples ``rest`` from iteration ``start``; the others are final."""
    if rest.size:
        c, s = c.copy(), s.copy()
        c[:, rest], s[:, rest], converged[rest], det[rest] = newton(
            c[:, rest], s[:, rest], circ.take(rest), side, iterations, start)
    return c, s, converged, det


def track(
    family: CircleFamily,
    q0: np.ndarray,
    cs0: tuple[np.ndarray, np.ndarray],
    q1: np.ndarray,
    sign: float,
    steps: int = 1,
    tangent0: np.ndarray | None = None,
    iterations: int = TOL.newton_iterations,
    curvature: float = 0.0,
    rescued: list | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continue solutions from (q0, cs0) along straight lines to q1, staying on one branch.

    Each substep predicts with the tangent dpsi = -F_psi^-1 F_q dq and corrects with Newton.
    A substep is refused, and its sample flagged, when Newton does not converge, when
    det F_psi changes sign (a fold was crossed: the solution merged with its partner), or
    when the corrector lands far from the prediction (a jump to another assembly mode).

    q0, q1 : (3, N); cs0 : unit vectors (c, s), each (3, N); sign : sign of det F_psi on the
    branch; tangent0 : (3, 3, N) dpsi/dq at the start, if already known; curvature : the
    corrector may also land up to curvature |dq|^2 from the prediction (TOL.jump_curvature,
    for branches where the prediction itself is near zero; 0: the plain test); rescued : a
    list that gets, per refusing substep, how many samples the jump test alone refused that
    TOL.jump_curvature would have let through (none: the allowance changes nothing here).
    returns (c, s, ok (N,) bool); c and s are NaN where not ok
    """
    N = q0.shape[1]
    dq = (q1 - q0) / steps
    c_out, s_out = np.full((3, N), np.nan), np.full((3, N), np.nan)
    live = np.flatnonzero(np.isfinite(cs0[0]).all(axis=0) & np.isfinite(dq).all(axis=0))
    c, s = cs0[0][:, live], cs0[1][:, live]
    q0, dq = q0[:, live], dq[:, live]
    G = None if tangent0 is None else tangent0[:, :, live]
    for k in range(steps):
        if live.size == 0:
            break
        if G is None:
            G = tangent(c, s, family.circles(q0 + k * dq))
        dpsi = G[:, 0] * dq[0] + G[:, 1] * dq[1] + G[:, 2] * dq[2]
        dpsi[~np.isfinite(dpsi)] = 0.0
        cp, sp = rotate(c, s, dpsi)
        c, s, converged, det = newton(cp, sp, family.circles(q0 + (k + 1) * dq), family.side,
                                      iterations)
        # Angle between corrected and predicted points, from the cross and dot products.
        miss = np.max(np.abs(cp * s - sp * c), axis=0)
        ahead = np.min(cp * c + sp * s, axis=0) > 0.0
        allowed = np.maximum(TOL.jump_ratio * np.max(np.abs(dpsi), axis=0) + TOL.jump_floor_rad,
                             curvature * np.max(dq * dq, axis=0))
        keep = converged & (np.sign(det) == sign) & (miss <= allowed) & ahead
        if rescued is not None and not keep.all():
            lenient = np.maximum(allowed, TOL.jump_curvature * np.max(dq * dq, axis=0))
            rescued.append(int(np.count_nonzero(
                ~keep & converged & (np.sign(det) == sign) & (miss <= lenient) & ahead)))
        if not keep.all():
            live, c, s, q0, dq = live[keep], c[:, keep], s[:, keep], q0[:, keep], dq[:, keep]
        G = None
    c_out[:, live], s_out[:, live] = c, s
    ok = np.zeros(N, dtype=bool)
    ok[live] = True
    return c_out, s_out, ok


def _partner_angles(rho_i, z_i, circ: Circles, j: int, side: float):
    """psi_j of the (up to) two points on circle j at distance s from P_i = (rho_i, z_i).

    Expanding |P_i - P_j|^2 = s^2 gives A cos psi_j + B sin psi_j = -C0.
    returns (psi_plus, psi_minus, valid), each (M,)
    """
    cr, cz, R = circ.cr[j, 0], circ.cz[j, 0], circ.R[j, 0]
    A = R * (2.0 * cr + rho_i)
    B = 2.0 * R * (cz - z_i)
    C0 = cr * cr + cz * cz + R * R + rho_i * cr - 2.0 * z_i * cz + rho_i**2 + z_i**2 - side**2
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = -C0 / np.hypot(A, B)
    base = np.arctan2(B, A)
    spread = np.arccos(np.clip(ratio, -1.0, 1.0))
    return base + spread, base - spread, np.abs(ratio) <= 1.0


def all_modes(circ: Circles, side: float, samples: int = TOL.mode_samples) -> np.ndarray:
    """Every real solution psi of one configuration (up to 16 assembly modes).

    Reduces the system to one unknown: for each psi_1 on a fine grid, the equations of pairs
    (1,2) and (3,1) give psi_2 and psi_3 in closed form (two each); the equation of pair
    (2,3) is then a function of psi_1 on four branches whose sign changes bracket the roots.
    Brackets are bisected and every root is polished by Newton on the full system.
    Where a partner point ceases to exist its two branches meet; that end is used as a
    bracket end (:func:`wscli.kinematics.roots.sign_change_roots`). A double root (two modes
    merging, at a fold) can still be missed; tests compare the list with random Newton starts.

    circ : Circles of one sample (N = 1)
    returns (K, 3) float psi in [0, 2 pi), the distinct solutions, K <= 16
    """

    def branch_values(p1: np.ndarray, branch: int):
        rho1 = circ.cr[0, 0] + circ.R[0, 0] * np.cos(p1)
        z1 = circ.cz[0, 0] + circ.R[0, 0] * np.sin(p1)
        p2 = _partner_angles(rho1, z1, circ, 1, side)
        p3 = _partner_angles(rho1, z1, circ, 2, side)
        psi = np.stack([p1, p2[branch // 2], p3[branch % 2]])  # (3, M)
        rho = circ.cr + circ.R * np.cos(psi)
        z = circ.cz + circ.R * np.sin(psi)
        g = residual(rho, z, side)[1]
        return psi, np.where(p2[2] & p3[2], g, np.nan)

    grid = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    found = []
    for branch in range(4):
        roots = sign_change_roots(lambda p, b=branch: branch_values(p, b)[1], grid, 2.0 * np.pi)
        if roots.size:
            found.append(branch_values(roots, branch)[0])
    if not found:
        return np.empty((0, 3))
    psi = np.concatenate(found, axis=1)
    psi = psi[:, np.isfinite(psi).all(axis=0)]
    wide = Circles(*(np.repeat(x, psi.shape[1], axis=1) for x in (
        circ.cr, circ.cz, circ.R, circ.dcr, circ.dcz, circ.dR)))
    c, s, ok, _ = newton(np.cos(psi), np.sin(psi), wide, side)
    polished = np.mod(np.arctan2(s[:, ok], c[:, ok]), 2.0 * np.pi).T
    distinct: list[np.ndarray] = []
    for p in polished:
        if all(np.max(np.abs(wrap(p - d))) > TOL.same_mode_rad for d in distinct):
            distinct.append(p)
    return np.array(distinct).reshape(-1, 3)


def wrap(x: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (x + np.pi) % (2.0 * np.pi) - np.pi
