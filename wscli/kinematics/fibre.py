"""The fibre of a position: the actuator sets that put o2 at a given point x, a 3-D set in the
6-D actuator box, and least squares over it.

The orientations the chair can take at x are the images of the fibre (DESIGN.md s.7), so
questions such as "the smallest tilt at x" are least-squares problems on it: minimise
|r(q)|^2 subject to o2(q) = x (Eq. 4a, 5b), theta and r within their limits, on the home
branch. :func:`least_squares` solves them for N points at once by a damped Gauss-Newton
(Levenberg-Marquardt) iteration on the equality-constrained linearisation (the KKT system of
the step), with the actuators at a limit that the step would push out held there (an active
set). Derivatives are forward differences of the forward kinematics from the point's own
FK, already known: six FK per point and step, cheaper than the analytic S-PM Jacobian (Eq.
32) at these batch sizes and exact to about 1e-7. Against central ones (twelve FK, exact
to 1e-9) on the bundled sweeps' tilt fields: 99.9 % of the 28,257 nodes within 5e-8 rad of
their least tilt, 9 further off (8 higher, by up to 8e-4 rad), and 9, above every level,
that no longer reach their fibre; every volume within 1 % of its error.

For the tilt (the angle between the chair's z axis and the base z axis, DESIGN.md s.7) the
residual is the horizontal part (z1, z2) of the chair's z axis R_rel e3: its norm is
sin(tilt), so its least squares give the least tilt.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from wscli.kinematics import batch
from wscli.kinematics.simulator import Simulator

#: Central-difference step, as a share of each actuator's span.
_FD = 1e-7
#: Iterations of the damped Gauss-Newton.
STEPS = 40
#: The position residual |o2 - x| [m] below which a point is on the fibre.
ON_FIBRE = 1e-9
#: Weight of the position residual in the merit |r|^2 + w |o2 - x|^2 [1/m^2]: the steps hold
#: the position exactly to first order, the merit only guards against a step that leaves it.
_MERIT_POSITION = 1e6
#: Relative gain of the merit below which a point has settled.
_SETTLED = 1e-6
#: A merit below this is nil: the residual vanishes and the point is on its fibre.
_NIL = 1e-18
#: Chord steps that bring a trial step back onto the fibre.
_CHORD_STEPS = 3
#: The damping every point starts with. The first step from a seed elsewhere in the node's
#: cell is long (a third of the actuators' spans): started at 1e-3, 99.5 % of the paper
#: design's 10,362 tilt-field nodes had their steps rejected until the damping had grown to
#: 10-60, seven iterations that moved nothing.
_DAMPING_START = 30.0
#: A rejected step shorter than this share of every actuator's span ends a point's
#: iteration: at its least value the steps are the difference quotients' noise (a few 1e-7),
#: and were rejected until the damping grew past 1e8 (ten to twenty iterations more).
_STILL = 1e-6


def tilt(R: np.ndarray, R_home: np.ndarray) -> np.ndarray:
    """(N,) tilt [rad] of (N, 3, 3) orientations: arccos of R_rel[2, 2], R_rel = R R_home^T."""
    z = R[:, 2, :] @ R_home[2]  # (R R_home^T)[2, 2], without the whole product
    return np.arccos(np.clip(z, -1.0, 1.0))


def tilt_residual(R_home: np.ndarray) -> Callable:
    """The residual (N, 2) whose norm is sin(tilt): the horizontal part of R_rel e3."""

    def residual(fk, params=None) -> np.ndarray:
        return fk.R[:, :2, :] @ R_home[2]  # (R R_home^T)[:2, 2]

    return residual


def least_squares(sim: Simulator, q0: np.ndarray, x: np.ndarray, residual: Callable,
                  steps: int = STEPS, params: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimise |residual(fk(q), params)|^2 over the fibres of the points x (N, 3), from q0
    (N, 6); ``params`` (N, k), if given, are each point's own parameters of the residual.

    returns q (N, 6); value (N,) |residual| there (inf where the point never reached its
    fibre); on (N,) whether o2(q) = x to :data:`ON_FIBRE` within the box on the home branch.
    q0 need not be on the fibre: the first steps bring it there (least-norm)."""
    m = sim.machine
    lo, span = m.lower, m.upper - m.lower
    x = np.asarray(x, float)
    u = np.clip((restore(sim, q0, x) - lo) / span, 0.0, 1.0)
    N = len(u)
    lam = np.full(N, _DAMPING_START)
    P = np.zeros((N, 0)) if params is None else np.asarray(params, float).reshape(N, -1)
    fk = sim.fk(lo + span * u, bulk=True)
    r, c = _residuals(fk, x, residual, P)
    merit = _merit(r, c)
    nr = r.shape[1]
    # The difference quotients at u, kept while u stays (a rejected step only raises the
    # damping: the next step is solved from the same A and C).
    A_at, C_at = np.zeros((N, nr, 6)), np.zeros((N, 3, 6))
    good_at, stale = np.zeros(N, dtype=bool), np.ones(N, dtype=bool)
    for _ in range(steps):
        # Settled where the damping has grown past any useful step, or where the merit is
        # already nil (a residual that can vanish: every hinge cleared, on the fibre).
        live = np.flatnonzero(np.isfinite(merit) & (lam < 1e8) & (merit > _NIL))
        if not len(live):
            break
        ul = u[live]
        fresh = live[stale[live]]
        if len(fresh):
            A_at[fresh], C_at[fresh], good_at[fresh] = _quotients(
                sim, u[fresh], x[fresh], residual, P[fresh], r[fresh], c[fresh])
            stale[fresh] = False
        A, C, good = A_at[live], C_at[live], good_at[live]
        d = step(A, C, r[live], c[live], lam[live], ul, good)
        cand = np.clip(ul + d, 0.0, 1.0)
        # Back onto the fibre before judging the step (a step along the fibre leaves it at
        # second order, which the merit would weigh above the gain: the Maratos effect):
        # chord steps through this point's C, one FK each. They leave the actuators the step
        # took to a limit there (while three or more stay free to restore the position): a
        # chord through every actuator moved them back inside, so that a point whose least
        # tilt lies on a limit crept towards it by a share each step and stopped short
        # (measured on the paper design's tilt field: after 30 steps 22 % of the nodes were
        # more than 1e-3 rad above their least tilt, up to 0.019 rad; 0.05 % now).
        at_limit = (cand <= 0.0) | (cand >= 1.0)
        at_limit &= (at_limit.sum(axis=1) <= 3)[:, None]
        Cg = np.where(good[:, None, None] & ~at_limit[:, None, :], C, 0.0)
        gram = Cg @ np.swapaxes(Cg, 1, 2)
        gram += (1e-14 * np.trace(gram, axis1=1, axis2=2) + 1e-300)[:, None, None] * np.eye(3)
        back = np.swapaxes(Cg, 1, 2) @ _inverse3(gram)  # C^T (C C^T)^-1 (k, 6, 3)
        for _ in range(_CHORD_STEPS):  # (the position only: the residual is not needed)
            tf = sim.fk(lo + span * cand, bulk=True)
            cn = _position_error(tf, x[live])
            fix = np.einsum("kij,kj->ki", back, np.nan_to_num(cn))
            cand = np.clip(cand - fix, 0.0, 1.0)
        tf = sim.fk(lo + span * cand, bulk=True)
        rn, cn = _residuals(tf, x[live], residual, P[live])
        mn = _merit(rn, cn)
        better = good & (mn < merit[live])
        # Settled: a step that gains almost nothing ends the point's iteration.
        lam[live[better & (merit[live] - mn < _SETTLED * merit[live] + 1e-20)]] = np.inf
        take = live[better]
        u[take], r[take], c[take], merit[take] = cand[better], rn[better], cn[better], \
            mn[better]
        stale[take] = True
        lam[take] = np.maximum(lam[take] / 3.0, 1e-9)  # (inf stays inf)
        lam[live[~better]] *= 4.0
        lam[live[~better & (np.abs(cand - ul).max(axis=1) < _STILL)]] = np.inf
    q = restore(sim, lo + span * u, x)
    fk = sim.fk(q, bulk=True)
    r, c = _residuals(fk, x, residual, P)
    on = fk.assembled & (np.linalg.norm(c, axis=1) < ON_FIBRE)
    value = np.where(on, np.linalg.norm(r, axis=1), np.inf)
    return q, value, on


def _inverse3(M: np.ndarray) -> np.ndarray:
    """Inverses of (k, 3, 3) positive definite matrices by their adjugates: LAPACK's inverse
    per 3 x 3 matrix takes 6 times as long. Each is scaled by its mean diagonal first, so that
    a tiny one (an all-zero Gram matrix, regularised to 1e-300 I) is inverted to 1e300 I as
    LAPACK does, not to 0 / 0 (its determinant and adjugate underflow)."""
    s = np.trace(M, axis1=1, axis2=2) / 3.0
    N = M / s[:, None, None]
    a, b, c = N[:, 0, 0], N[:, 0, 1], N[:, 0, 2]
    d, e, f = N[:, 1, 0], N[:, 1, 1], N[:, 1, 2]
    g, h, i = N[:, 2, 0], N[:, 2, 1], N[:, 2, 2]
    adj = np.stack([e * i - f * h, c * h - b * i, b * f - c * e,
                    f * g - d * i, a * i - c * g, c * d - a * f,
                    d * h - e * g, b * g - a * h, a * e - b * d], axis=1).reshape(-1, 3, 3)
    det = a * adj[:, 0, 0] + b * adj[:, 1, 0] + c * adj[:, 2, 0]
    return adj / (det * s)[:, None, None]


def _quotients(sim: Simulator, u: np.ndarray, x: np.ndarray, residual: Callable,
               P: np.ndarray, r: np.ndarray, c: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward differences at the normalised actuators u (k, 6), where the residual r (k,
    nr) and the position error c (k, 3) are already known, backward at an upper limit: A
    (k, nr, 6) of the residual, C (k, 3, 6) of o2, and where both are finite (k,)."""
    m = sim.machine
    lo, span = m.lower, m.upper - m.lower
    trial, width = _moves(u)
    moved = sim.fk_moves(lo + span * trial)
    rt, ct = _residuals(moved, np.repeat(x, 6, axis=0), residual, np.repeat(P, 6, axis=0))
    k = len(u)
    rt, ct = rt.reshape(k, 6, -1), ct.reshape(k, 6, 3)
    A = np.swapaxes((rt - r[:, None, :]) / width[..., None], 1, 2)
    C = np.swapaxes((ct - c[:, None, :]) / width[..., None], 1, 2)
    good = np.isfinite(A).all(axis=(1, 2)) & np.isfinite(C).all(axis=(1, 2))
    return A, C, good


def _moves(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(trial (k, 6, 6), width (k, 6)): row j of each set moves actuator j alone by _FD of
    its span, down where up would leave the box; width the move, signed, as rounded."""
    eye = np.eye(6, dtype=bool)
    up = u[:, None, :] + _FD
    trial = np.where(eye, np.where(up <= 1.0, up, u[:, None, :] - _FD), u[:, None, :])
    return trial, trial[:, np.arange(6), np.arange(6)] - u


def restore(sim: Simulator, q: np.ndarray, x: np.ndarray, steps: int = 6,
            hold: list[int] | None = None) -> np.ndarray:
    """q (N, 6) moved onto the fibres of x (N, 3) by least-norm Newton steps on the position
    alone (the actuators at a limit, and those of ``hold``, held), so that o2 = x to
    rounding."""
    m = sim.machine
    lo, span = m.lower, m.upper - m.lower
    u = np.clip((np.asarray(q, float) - lo) / span, 0.0, 1.0)
    fixed = np.zeros(6, dtype=bool)
    if hold:
        fixed[list(hold)] = True
    for _ in range(steps):
        fk = sim.fk(lo + span * u, bulk=True)
        c = _position_error(fk, x)
        todo = np.flatnonzero(np.isfinite(c).all(axis=1) & (np.abs(c).max(axis=1) > 1e-13))
        if not len(todo):
            break
        ul, none = u[todo], np.zeros((len(todo), 0))
        A, C, good = _quotients(sim, ul, x[todo], _no_objective, none, none, c[todo])
        d = step(A, C, none, c[todo], np.zeros(len(todo)), ul, good, fixed)
        u[todo[good]] = np.clip(ul[good] + d[good], 0.0, 1.0)
    return lo + span * u


def _no_objective(fk, params) -> np.ndarray:
    """The residual of :func:`restore`: none (the position alone)."""
    return np.zeros((len(fk.o2), 0))


def _residuals(fk, x, residual, params) -> tuple[np.ndarray, np.ndarray]:
    """(residual (N, nr), position error o2 - x (N, 3)); NaN where FK did not assemble."""
    r = np.where(fk.assembled[:, None], residual(fk, params), np.nan)
    return r, _position_error(fk, x)


def _position_error(fk, x) -> np.ndarray:
    """(N, 3) o2 - x, NaN where FK did not assemble."""
    return np.where(fk.assembled[:, None], fk.o2 - x, np.nan)


def _merit(r: np.ndarray, c: np.ndarray) -> np.ndarray:
    value = (r**2).sum(axis=1) + _MERIT_POSITION * (c**2).sum(axis=1)
    return np.where(np.isfinite(value), value, np.inf)


def step(A, C, r, c, lam, u, good, fixed=None) -> np.ndarray:
    """:func:`_step`, compiled where numba is (:func:`_fast_step`; equal to rounding)."""
    if not batch.available():
        return _step(A, C, r, c, lam, u, good, fixed)
    f = np.ascontiguousarray
    args = (f(A, float), f(C, float), f(r, float), f(c, float), f(lam, float), f(u, float),
            f(good, bool), np.zeros(6, bool) if fixed is None else f(fixed, bool))
    out = np.zeros((len(args[0]), 6))
    batch.in_parts(lambda a, b, _: _fast_step(*args, a, b, out), len(out), least=64)
    return out


def _step(A, C, r, c, lam, u, good, fixed=None) -> np.ndarray:
    """(k, 6) the damped constrained Gauss-Newton step in the normalised actuators u, by the
    null-space method: the least-norm step d0 that restores the position (C d = -c) plus the
    damped Gauss-Newton step y in the null space Z of C, (B^T B + lam s I) y = -B^T (r + A d0)
    with B = A Z and s the mean curvature of B^T B (the damping is scaled within the fibre:
    on a badly conditioned design the fibre turns the chair far less than the box does).
    The actuators at a limit that the step would push out are held (rows e_i d = 0 join the
    constraint), solved up to three times; those of ``fixed`` (6,) always are."""
    k = len(u)
    held = np.zeros((k, 6), dtype=bool)
    if fixed is not None:
        held |= fixed
    A = np.where(good[:, None, None], A, 0.0)
    C = np.where(good[:, None, None], C, 0.0)
    r = np.where(good[:, None], r, 0.0)
    c = np.where(good[:, None], c, 0.0)
    d = np.zeros((k, 6))
    eye = np.eye(6)
    for _ in range(3):
        M = np.concatenate([C, np.where(held[:, :, None], eye, 0.0)], axis=1)  # (k, 9, 6)
        U, sv, Vt = np.linalg.svd(M, full_matrices=False)  # (k, 9, 6), (k, 6), (k, 6, 6)
        rank = sv > 1e-9 * np.maximum(sv[:, :1], 1e-300)
        # The least-norm restoring step from the same SVD: V diag(1/s) U^T [-c; 0].
        inv = np.divide(1.0, sv, out=np.zeros_like(sv), where=rank)
        d0 = np.einsum("kji,kj->ki", Vt, inv * np.einsum("kji,kj->ki", U[:, :3, :], -c))
        Z = np.swapaxes(Vt, 1, 2) * (~rank)[:, None, :]  # (k, 6, 6), null directions only
        if A.shape[1]:
            B = A @ Z  # (k, nr, 6)
            G = np.swapaxes(B, 1, 2) @ B
            nz = np.maximum((~rank).sum(axis=1), 1)
            s = np.maximum(np.trace(G, axis1=1, axis2=2) / nz, 1e-300)
            G = G + (lam * s)[:, None, None] * eye + np.where(rank[:, :, None], eye, 0.0)
            g = np.einsum("kij,ki->kj", B, r + np.einsum("kij,kj->ki", A, d0))
            y = -np.linalg.solve(G, g[..., None])[..., 0]
            d = d0 + np.einsum("kij,kj->ki", Z, y)
        else:
            d = d0
        d = np.where(held, 0.0, d)
        push = ((u <= 0.0) & (d < 0.0)) | ((u >= 1.0) & (d > 0.0))
        if not (push & ~held).any():
            break
        held |= push
    return d


# -- the step, compiled ---------------------------------------------------------------------
# The same step as :func:`_step`, one point per loop iteration without LAPACK. The SVD of the
# stacked rows M = [C; e_i of the held actuators] comes from one-sided (Hestenes) Jacobi on
# M^T, which keeps small singular values to high relative accuracy as LAPACK's does: M =
# V diag(sv) (W / sv)^T. The null-space system is solved in projector form,
# (P H P + lam s P + I - P) w = -P A^T (r + A d0) with P = Z Z^T, which equals the basis
# form's (Z^T H Z + lam s I) y = -Z^T A^T (r + A d0), w = Z y. NumPy's batched SVD of the
# (k, 9, 6) stacks was 6 of the tilt field's 13 s.

if batch.available():
    njit = batch.njit

    @njit
    def _jacobi_svd(C, held, W, V, sv):
        """The SVD of M = [C (3, 6); e_i for held i] (rows), m = 3 + held rows: W[:, :m]
        (6, m) holds M^T with orthogonal columns of norms sv[:m], V[:m, :m] the rotations,
        so M = V diag(sv) (W / sv)^T. Returns m."""
        m = 3
        for i in range(6):
            for j in range(3):
                W[i, j] = C[j, i]
        for h in range(6):
            if held[h]:
                for i in range(6):
                    W[i, m] = 1.0 if i == h else 0.0
                m += 1
        for i in range(m):
            for j in range(m):
                V[i, j] = 1.0 if i == j else 0.0
        for _ in range(40):
            rotated = False
            for p in range(m - 1):
                for q in range(p + 1, m):
                    a = b = g = 0.0
                    for i in range(6):
                        a += W[i, p] * W[i, p]
                        b += W[i, q] * W[i, q]
                        g += W[i, p] * W[i, q]
                    if g == 0.0 or abs(g) <= 1e-15 * np.sqrt(a * b):
                        continue
                    rotated = True
                    zeta = (b - a) / (2.0 * g)
                    t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                    cs = 1.0 / np.sqrt(1.0 + t * t)
                    sn = cs * t
                    for i in range(6):
                        wp, wq = W[i, p], W[i, q]
                        W[i, p], W[i, q] = cs * wp - sn * wq, sn * wp + cs * wq
                    for i in range(m):
                        vp, vq = V[i, p], V[i, q]
                        V[i, p], V[i, q] = cs * vp - sn * vq, sn * vp + cs * vq
            if not rotated:
                break
        for j in range(m):
            s = 0.0
            for i in range(6):
                s += W[i, j] * W[i, j]
            sv[j] = np.sqrt(s)
        return m

    @njit
    def _solve6(M, b, x):
        """x = M^-1 b for one (6, 6) system by Gaussian elimination with partial pivoting
        (M and b overwritten)."""
        for col in range(6):
            piv = col
            for i in range(col + 1, 6):
                if abs(M[i, col]) > abs(M[piv, col]):
                    piv = i
            if piv != col:
                for j in range(6):
                    M[col, j], M[piv, j] = M[piv, j], M[col, j]
                b[col], b[piv] = b[piv], b[col]
            if M[col, col] == 0.0:
                M[col, col] = 1e-300
            for i in range(col + 1, 6):
                f = M[i, col] / M[col, col]
                if f != 0.0:
                    for j in range(col, 6):
                        M[i, j] -= f * M[col, j]
                    b[i] -= f * b[col]
        for i in range(5, -1, -1):
            s = b[i]
            for j in range(i + 1, 6):
                s -= M[i, j] * x[j]
            x[i] = s / M[i, i]

    @njit
    def _fast_step(A, C, r, c, lam, u, good, fixed, start, stop, out):
        """:func:`_step` of points start .. stop, compiled, into out (the same arguments;
        ``fixed`` a (6,) bool array). One kernel, not a call per point: a call passing the
        point's rows counted a reference to each (atomic operations), and its scratch was
        allocated for each point; this way it takes 5 to 10 % less time and compiles in a
        quarter less."""
        nr = A.shape[1]
        held = np.empty(6, np.bool_)
        W, V, sv = np.empty((6, 9)), np.empty((9, 9)), np.empty(9)
        P, M = np.empty((6, 6)), np.empty((6, 6))
        AP, res, g, w = np.empty((nr, 6)), np.empty(nr), np.empty(6), np.empty(6)
        for n in range(start, stop):
            if not good[n]:  # elsewhere every input is zeroed: the step is nil
                continue
            for i in range(6):
                held[i] = fixed[i]
            for i in range(6):
                out[n, i] = 0.0
            for _ in range(3):
                m = _jacobi_svd(C[n], held, W, V, sv)
                top = 0.0
                for j in range(m):
                    top = max(top, sv[j])
                cut = 1e-9 * max(top, 1e-300)
                # d0 = (W / sv) diag(1 / sv) V[:3]^T (-c), the least-norm restoring step, and
                # P = I - sum (W / sv)(W / sv)^T over the rank, the null space's projector.
                rank = 0
                for i in range(6):
                    out[n, i] = 0.0
                    for j in range(6):
                        P[i, j] = 1.0 if i == j else 0.0
                for j in range(m):
                    if sv[j] <= cut:
                        continue
                    rank += 1
                    y = 0.0
                    for i in range(3):
                        y -= V[i, j] * c[n, i]
                    y /= sv[j] * sv[j]
                    for i in range(6):
                        out[n, i] += W[i, j] * y
                        for q in range(6):
                            P[i, q] -= W[i, j] * W[q, j] / (sv[j] * sv[j])
                if nr > 0:
                    fro = 0.0
                    for a in range(nr):
                        e = r[n, a]
                        for i in range(6):
                            e += A[n, a, i] * out[n, i]
                            h = 0.0
                            for q in range(6):
                                h += A[n, a, q] * P[q, i]
                            AP[a, i] = h
                            fro += h * h
                        res[a] = e
                    s = max(fro / max(6 - rank, 1), 1e-300)
                    for i in range(6):
                        gi = 0.0
                        for a in range(nr):
                            gi += AP[a, i] * res[a]
                        g[i] = -gi
                        for j in range(6):
                            h = 0.0
                            for a in range(nr):
                                h += AP[a, i] * AP[a, j]
                            M[i, j] = h + (lam[n] * s - 1.0) * P[i, j] + (1.0 if i == j else 0.0)
                    _solve6(M, g, w)
                    for i in range(6):
                        out[n, i] += w[i]
                push = False
                for i in range(6):
                    if held[i]:
                        out[n, i] = 0.0
                    elif (u[n, i] <= 0.0 and out[n, i] < 0.0) or (u[n, i] >= 1.0
                                                                   and out[n, i] > 0.0):
                        push = True
                        held[i] = True
                if not push:
                    break
