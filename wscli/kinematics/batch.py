"""Kinematics of large batches, one sample per loop iteration in compiled (numba) code: the
forward kinematics of one mechanism, the terminal pose by superposition, the root search
of the inverse kinematics over many poses (and its Newton polish), and the level chair's best
heights along each continuum.

Forward kinematics, per sample, does what the NumPy path does in bulk, with the same rules and
tolerances:
1. :meth:`BranchAtlas._solve_chunk`: one step from the nearest atlas node with the node's
   stored tangent, Newton, and the refusals of :func:`wscli.kinematics.triangle.track`;
2. :meth:`BranchAtlas._solve_hard` for refused samples in a cell with a corner on the branch:
   up to HARD_CORNERS nearest such corners, 2 ceil(distance) substeps with fresh tangents;
3. :func:`wscli.kinematics.mechanisms.outer_pose` / ``inner_pose``;
4. the constraint check of ``outer_constraint_residuals`` / ``inner_constraint_residuals``
   and the TOL.constraint_m flag of ``Simulator``.
Samples outside the actuator box are handed back to the NumPy path. Tests compare the two
paths sample by sample.

All per-sample work is scalar code inside one loop over a range of samples: a per-sample
call passing arrays would reference-count each of them (atomic operations), costing more than
the maths. The loops are serial kernels that :func:`in_parts` runs in pieces on one thread per
core (they release the interpreter lock), not numba parallel loops, whose lowering doubled the
time a fresh install spends compiling them.
The kernels compile on first use and are cached on disk; :data:`MIN_BATCH` keeps small calls
(a single ``wscli fk``) on NumPy, so they never wait for the compiler.
"""

from __future__ import annotations

import itertools
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from wscli.geometry import AXES, RADIAL
from wscli.tolerances import TOL

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; this keeps NumPy usable
    numba = None

#: Batches smaller than this stay on the NumPy path (no JIT wait for a handful of poses).
MIN_BATCH = 20_000

OUTER, INNER = 0, 1
# Components of the radial unit vectors u_j and revolute axes R_j (both have no z part).
_UX, _UY = np.ascontiguousarray(RADIAL[:, 0]), np.ascontiguousarray(RADIAL[:, 1])
_AX, _AY = np.ascontiguousarray(AXES[:, 0]), np.ascontiguousarray(AXES[:, 1])


def available() -> bool:
    return numba is not None


def compiled() -> bool:
    """Whether the compiled kernels run: numba is installed and WSCLI_KERNEL=numpy does not
    ask for the NumPy paths instead. The one switch every compiled loop of wscli asks."""
    return numba is not None and os.environ.get("WSCLI_KERNEL", "auto") != "numpy"


if numba is not None:
    njit = numba.njit(cache=True, nogil=True, error_model="numpy")
    pnjit = numba.njit(cache=True, parallel=True, nogil=True, error_model="numpy")
    prange = numba.prange

    @njit
    def _circle(kind, p0, p1, p2, q):
        """(cr, cz, R, dcr, dcz, dR) of one leg's circle (as the circle families):
        (p0, p1, p2) = (E1, d1_j, d2_j) outer, (e2, -, -) inner."""
        if kind == OUTER:
            cr, cz = p0 - p1 * np.cos(q), p1 * np.sin(q)
            return cr, cz, p2, cz, p0 - cr, 0.0
        return p0, 0.0, q, 0.0, 0.0, 1.0

    @njit
    def _rotate(c, s, d):
        """As triangle.rotate."""
        cn = c - s * d
        sn = s + c * d
        norm = 1.0 / np.sqrt(cn * cn + sn * sn)
        return cn * norm, sn * norm

    @njit
    def _pair(rk, zk, drk, dzk, rn, zn, drn, dzn, side):
        """Pair equation f and its partials by point k's and point next's parameter, given
        each point's rate (dr, dz) with that parameter (as triangle._partials)."""
        zz = 2.0 * (zk - zn)
        f = rk * rk + rn * rn + rk * rn + 0.25 * zz * zz - side * side
        return f, (2.0 * rk + rn) * drk + zz * dzk, (2.0 * rn + rk) * drn - zz * dzn

    @njit
    def _equations(cr0, cz0, R0, c0, s0, cr1, cz1, R1, c1, s1, cr2, cz2, R2, c2, s2, side):
        """Points, pair residuals and dF/dpsi diagonals (as triangle.points, residual and
        jacobian_psi). returns (f0, f1, f2, a0, a1, a2, b0, b1, b2, r0, z0, r1, z1, r2, z2)."""
        r0, z0 = cr0 + R0 * c0, cz0 + R0 * s0
        r1, z1 = cr1 + R1 * c1, cz1 + R1 * s1
        r2, z2 = cr2 + R2 * c2, cz2 + R2 * s2
        f0, a0, b0 = _pair(r0, z0, -R0 * s0, R0 * c0, r1, z1, -R1 * s1, R1 * c1, side)
        f1, a1, b1 = _pair(r1, z1, -R1 * s1, R1 * c1, r2, z2, -R2 * s2, R2 * c2, side)
        f2, a2, b2 = _pair(r2, z2, -R2 * s2, R2 * c2, r0, z0, -R0 * s0, R0 * c0, side)
        return f0, f1, f2, a0, a1, a2, b0, b1, b2, r0, z0, r1, z1, r2, z2

    @njit
    def _cyclic_solve(a0, a1, a2, b0, b1, b2, f0, f1, f2):
        """As triangle.cyclic_solve."""
        inv = 1.0 / (a0 * a1 * a2 + b0 * b1 * b2)
        return ((a1 * a2 * f0 - b0 * a2 * f1 + b0 * b1 * f2) * inv,
                (b1 * b2 * f0 + a0 * a2 * f1 - a0 * b1 * f2) * inv,
                (b0 * b2 * f1 - a1 * b2 * f0 + a0 * a1 * f2) * inv)

    @njit
    def _track_one(kind, p0, p1, p2, side, tol, step_tol, iterations, max_step, ratio, floor,
                   curve, sign,
                   qa0, qa1, qa2, c0, s0, c1, s1, c2, s2, q0, q1, q2, steps, use_g,
                   g0, g1, g2, g3, g4, g5, g6, g7, g8):
        """One sample of triangle.track: from (qa, c, s) to q in ``steps`` substeps; the first
        predictor uses the tangent g (row-major dpsi/dq) when use_g, later ones a fresh one.
        returns (ok, c0, s0, c1, s1, c2, s2, circles at q: cr0, cz0, R0, cr1, cz1, R1, cr2,
        cz2, R2) so the caller need not evaluate them again."""
        d0, d1, d2 = (q0 - qa0) / steps, (q1 - qa1) / steps, (q2 - qa2) / steps
        cr0 = cz0 = R0 = cr1 = cz1 = R1 = cr2 = cz2 = R2 = 0.0
        for k in range(steps):
            if k == 0 and use_g:
                e0 = g0 * d0 + g1 * d1 + g2 * d2
                e1 = g3 * d0 + g4 * d1 + g5 * d2
                e2 = g6 * d0 + g7 * d1 + g8 * d2
            else:  # dpsi = -F_psi^-1 F_q dq at the current point (triangle.tangent)
                cr0, cz0, R0, dcr0, dcz0, dR0 = _circle(kind, p0, p1[0], p2[0], qa0 + k * d0)
                cr1, cz1, R1, dcr1, dcz1, dR1 = _circle(kind, p0, p1[1], p2[1], qa1 + k * d1)
                cr2, cz2, R2, dcr2, dcz2, dR2 = _circle(kind, p0, p1[2], p2[2], qa2 + k * d2)
                (_, _, _, a0, a1, a2, b0, b1, b2, r0, z0, r1, z1, r2,
                 z2) = _equations(cr0, cz0, R0, c0, s0, cr1, cz1, R1, c1, s1, cr2, cz2, R2, c2,
                                  s2, side)
                qr0, qz0 = dcr0 + dR0 * c0, dcz0 + dR0 * s0
                qr1, qz1 = dcr1 + dR1 * c1, dcz1 + dR1 * s1
                qr2, qz2 = dcr2 + dR2 * c2, dcz2 + dR2 * s2
                _, aq0, bq0 = _pair(r0, z0, qr0, qz0, r1, z1, qr1, qz1, side)
                _, aq1, bq1 = _pair(r1, z1, qr1, qz1, r2, z2, qr2, qz2, side)
                _, aq2, bq2 = _pair(r2, z2, qr2, qz2, r0, z0, qr0, qz0, side)
                e0, e1, e2 = _cyclic_solve(a0, a1, a2, b0, b1, b2, aq0 * d0 + bq0 * d1,
                                           aq1 * d1 + bq1 * d2, aq2 * d2 + bq2 * d0)
                e0, e1, e2 = -e0, -e1, -e2
            e0 = e0 if np.isfinite(e0) else 0.0
            e1 = e1 if np.isfinite(e1) else 0.0
            e2 = e2 if np.isfinite(e2) else 0.0
            pred = max(abs(e0), abs(e1), abs(e2))
            cp0, sp0 = _rotate(c0, s0, e0)
            cp1, sp1 = _rotate(c1, s1, e1)
            cp2, sp2 = _rotate(c2, s2, e2)
            c0, s0, c1, s1, c2, s2 = cp0, sp0, cp1, sp1, cp2, sp2
            cr0, cz0, R0, _, _, _ = _circle(kind, p0, p1[0], p2[0], qa0 + (k + 1) * d0)
            cr1, cz1, R1, _, _, _ = _circle(kind, p0, p1[1], p2[1], qa1 + (k + 1) * d1)
            cr2, cz2, R2, _, _, _ = _circle(kind, p0, p1[2], p2[2], qa2 + (k + 1) * d2)
            converged = False
            a0 = a1 = a2 = b0 = b1 = b2 = 0.0
            for it in range(iterations + 1):  # triangle.newton
                f0, f1, f2, a0, a1, a2, b0, b1, b2, _, _, _, _, _, _ = _equations(
                    cr0, cz0, R0, c0, s0, cr1, cz1, R1, c1, s1, cr2, cz2, R2, c2, s2, side)
                converged = max(abs(f0), abs(f1), abs(f2)) < tol
                if it == iterations or converged:
                    break
                x0, x1, x2 = _cyclic_solve(a0, a1, a2, b0, b1, b2, f0, f1, f2)
                if np.isfinite(x0) and np.isfinite(x1) and np.isfinite(x2):
                    big = max(abs(x0), abs(x1), abs(x2))
                else:
                    big = np.inf
                    x0 = x1 = x2 = 0.0
                scale = max_step / big if big > max_step else 1.0
                c0, s0 = _rotate(c0, s0, -x0 * scale)
                c1, s1 = _rotate(c1, s1, -x1 * scale)
                c2, s2 = _rotate(c2, s2, -x2 * scale)
                if it > 0 and big < step_tol:  # settled (as triangle.newton)
                    converged = True
                    break
            det = a0 * a1 * a2 + b0 * b1 * b2
            miss = max(abs(cp0 * s0 - sp0 * c0), abs(cp1 * s1 - sp1 * c1),
                       abs(cp2 * s2 - sp2 * c2))
            ahead = (cp0 * c0 + sp0 * s0 > 0.0) and (cp1 * c1 + sp1 * s1 > 0.0) and (
                cp2 * c2 + sp2 * s2 > 0.0)
            if not (converged and np.isfinite(c0) and np.isfinite(c1) and np.isfinite(c2)
                    and np.sign(det) == sign
                    and miss <= max(ratio * pred + floor, curve * max(d0 * d0, d1 * d1, d2 * d2))
                    and ahead):
                return (False, c0, s0, c1, s1, c2, s2, cr0, cz0, R0, cr1, cz1, R1, cr2, cz2,
                        R2)
        return True, c0, s0, c1, s1, c2, s2, cr0, cz0, R0, cr1, cz1, R1, cr2, cz2, R2

    @njit
    def _fk(kind, p0, p1, p2, radius, platform, link, rows, node_ok, cell_ok, lower, upper,
            h, n, sign, q, side, tol, step_tol, fast_iterations, hard_iterations, hard_corners,
            max_step, ratio, floor, curve, constraint_tol, ux, uy, ax, ay, o, Rm, res, ok,
            retry):
        """Home-branch pose, its largest constraint residual, ok and retry (outside the box:
        for the NumPy path) for each q (3, N).

        Outer: {n11} in {n10}; inner: {n21} in {n20}. radius: triangle circumradius (e1, E2);
        platform: moving-platform joints (e1, e2); link: d2 (outer).
        """
        N = q.shape[1]
        nan = np.nan
        for i in range(N):
            q0, q1, q2 = q[0, i], q[1, i], q[2, i]
            ok[i] = False
            retry[i] = False
            res[i] = nan
            for a_ in range(3):
                o[i, a_] = nan
                for b_ in range(3):
                    Rm[i, a_, b_] = nan
            if (q0 < lower[0] or q1 < lower[1] or q2 < lower[2] or q0 > upper[0]
                    or q1 > upper[1] or q2 > upper[2]):
                retry[i] = True
                continue
            t0, t1, t2 = (q0 - lower[0]) / h[0], (q1 - lower[1]) / h[1], (q2 - lower[2]) / h[2]
            i0 = min(max(int(np.floor(t0 + 0.5)), 0), n - 1)
            i1 = min(max(int(np.floor(t1 + 0.5)), 0), n - 1)
            i2 = min(max(int(np.floor(t2 + 0.5)), 0), n - 1)
            k = (i0 * n + i1) * n + i2
            good = False
            # The two calls of _track_one pass its steps and use_g as np.int64 and np.bool_:
            # numba types a literal 1 or True as a type of its own, and compiled _track_one
            # once for each call (_fk's compile took 0.8 s longer, median of 4 pairs).
            c0 = s0 = c1 = s1 = c2 = s2 = 0.0
            cr0 = cz0 = R0 = cr1 = cz1 = R1 = cr2 = cz2 = R2 = 0.0
            if node_ok[k]:
                (good, c0, s0, c1, s1, c2, s2, cr0, cz0, R0, cr1, cz1, R1, cr2, cz2,
                 R2) = _track_one(
                    kind, p0, p1, p2, side, tol, step_tol, fast_iterations, max_step, ratio,
                    floor, curve, sign, rows[k, 0], rows[k, 1], rows[k, 2], rows[k, 3],
                    rows[k, 6], rows[k, 4], rows[k, 7], rows[k, 5], rows[k, 8], q0, q1, q2,
                    np.int64(1), np.bool_(True),
                    rows[k, 9], rows[k, 10], rows[k, 11], rows[k, 12], rows[k, 13],
                    rows[k, 14], rows[k, 15], rows[k, 16], rows[k, 17])
            if not good:
                # The fallback of BranchAtlas._solve_hard, in the same corner order.
                j0 = min(max(int(np.floor(t0)), 0), n - 2)
                j1 = min(max(int(np.floor(t1)), 0), n - 2)
                j2 = min(max(int(np.floor(t2)), 0), n - 2)
                if not cell_ok[(j0 * (n - 1) + j1) * (n - 1) + j2]:
                    continue
                dist = np.empty(8)
                for corner in range(8):
                    a, b, c = j0 + (corner >> 2), j1 + ((corner >> 1) & 1), j2 + (corner & 1)
                    kk = (a * n + b) * n + c
                    dist[corner] = np.sqrt((t0 - a) ** 2 + (t1 - b) ** 2 + (t2 - c) ** 2) \
                        if node_ok[kk] else np.inf
                for _ in range(hard_corners):
                    best = 0
                    for corner in range(1, 8):
                        if dist[corner] < dist[best]:
                            best = corner
                    if not np.isfinite(dist[best]):
                        break
                    a, b, c = j0 + (best >> 2), j1 + ((best >> 1) & 1), j2 + (best & 1)
                    kk = (a * n + b) * n + c
                    steps = 2 * max(int(np.ceil(dist[best])), 1)
                    dist[best] = np.inf
                    (good, c0, s0, c1, s1, c2, s2, cr0, cz0, R0, cr1, cz1, R1, cr2, cz2,
                     R2) = _track_one(
                        kind, p0, p1, p2, side, tol, step_tol, hard_iterations, max_step, ratio,
                        floor, curve, sign, rows[kk, 0], rows[kk, 1], rows[kk, 2], rows[kk, 3],
                        rows[kk, 6], rows[kk, 4], rows[kk, 7], rows[kk, 5], rows[kk, 8], q0, q1,
                        q2, steps,
                        np.bool_(False), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                    if good:
                        break
                if not good:
                    continue
            # Frame of the triangle (as mechanisms._axes).
            r0, z0 = cr0 + R0 * c0, cz0 + R0 * s0
            r1, z1 = cr1 + R1 * c1, cz1 + R1 * s1
            r2, z2 = cr2 + R2 * c2, cz2 + R2 * s2
            px0, px1, px2 = r0 * ux[0], r1 * ux[1], r2 * ux[2]
            py0, py1, py2 = r0 * uy[0], r1 * uy[1], r2 * uy[2]
            ox, oy, oz = (px0 + px1 + px2) / 3.0, (py0 + py1 + py2) / 3.0, (z0 + z1 + z2) / 3.0
            X0, X1, X2 = px0 - px2, py0 - py2, z0 - z2
            Y0, Y1, Y2 = 2.0 * px1 - px0 - px2, 2.0 * py1 - py0 - py2, 2.0 * z1 - z0 - z2
            nx = 1.0 / np.sqrt(X0 * X0 + X1 * X1 + X2 * X2)
            X0, X1, X2 = X0 * nx, X1 * nx, X2 * nx
            dd = X0 * Y0 + X1 * Y1 + X2 * Y2
            Y0, Y1, Y2 = Y0 - dd * X0, Y1 - dd * X1, Y2 - dd * X2
            ny = 1.0 / np.sqrt(Y0 * Y0 + Y1 * Y1 + Y2 * Y2)
            Y0, Y1, Y2 = Y0 * ny, Y1 * ny, Y2 * ny
            Z0, Z1, Z2 = X1 * Y2 - X2 * Y1, X2 * Y0 - X0 * Y2, X0 * Y1 - X1 * Y0
            if kind == OUTER:  # R1 has the axes as columns
                M00, M01, M02, M10, M11, M12, M20, M21, M22 = X0, Y0, Z0, X1, Y1, Z1, X2, Y2, Z2
                Ox, Oy, Oz = ox, oy, oz
            else:  # {n21} in {n20}: R2 has the axes as rows, o2 = -R2 o'
                M00, M01, M02, M10, M11, M12, M20, M21, M22 = X0, X1, X2, Y0, Y1, Y2, Z0, Z1, Z2
                Ox = -(X0 * ox + X1 * oy + X2 * oz)
                Oy = -(Y0 * ox + Y1 * oy + Y2 * oz)
                Oz = -(Z0 * ox + Z1 * oy + Z2 * oz)
            # Joint constraints from the pose alone (as the *_constraint_residuals).
            worst = 0.0
            for j in range(3):
                if j == 0:
                    qj, cr, cz = q0, cr0, cz0
                elif j == 1:
                    qj, cr, cz = q1, cr1, cz1
                else:
                    qj, cr, cz = q2, cr2, cz2
                Bx = Ox + platform * (M00 * ux[j] + M01 * uy[j])
                By = Oy + platform * (M10 * ux[j] + M11 * uy[j])
                Bz = Oz + platform * (M20 * ux[j] + M21 * uy[j])
                if kind == OUTER:
                    plane = ax[j] * Bx + ay[j] * By
                    dx, dy, dz = Bx - cr * ux[j], By - cr * uy[j], Bz - cz
                    length = np.sqrt(dx * dx + dy * dy + dz * dz) - link[j]
                else:
                    dx, dy, dz = Bx - radius * ux[j], By - radius * uy[j], Bz
                    wx = M00 * ax[j] + M01 * ay[j]
                    wy = M10 * ax[j] + M11 * ay[j]
                    wz = M20 * ax[j] + M21 * ay[j]
                    plane = wx * dx + wy * dy + wz * dz
                    length = np.sqrt(dx * dx + dy * dy + dz * dz) - qj
                worst = max(worst, abs(plane), abs(length))
            if not worst <= constraint_tol:
                continue
            o[i, 0], o[i, 1], o[i, 2] = Ox, Oy, Oz
            Rm[i, 0, 0], Rm[i, 0, 1], Rm[i, 0, 2] = M00, M01, M02
            Rm[i, 1, 0], Rm[i, 1, 1], Rm[i, 1, 2] = M10, M11, M12
            Rm[i, 2, 0], Rm[i, 2, 1], Rm[i, 2, 2] = M20, M21, M22
            res[i] = worst
            ok[i] = True

    @njit
    def _compose(o1, R1, o2l, R2, o2, R, start, stop):
        """o2 = o1 + R1 o2_local, R = R1 R2 (Eq. 4a, 5b), per sample start .. stop."""
        for i in range(start, stop):
            for a_ in range(3):
                acc = o1[i, a_]
                for b_ in range(3):
                    acc += R1[i, a_, b_] * o2l[i, b_]
                    t = 0.0
                    for k in range(3):
                        t += R1[i, a_, k] * R2[i, k, b_]
                    R[i, a_, b_] = t
                o2[i, a_] = acc


def fast_fk(atlas, kind: int, params: tuple, radius: float, platform: float, link,
            q: np.ndarray, hard_corners: int):
    """Compiled forward kinematics over q : (3, N). params : (E1, d1, d2) outer, with d1 and
    d2 (3,) per leg, or (e2,) inner; link : d2 (3,) per leg (outer).

    returns o (N, 3), R (N, 3, 3), residual (N,), ok (N,), retry (N,): samples outside the
    actuator box, left for the NumPy path; not-ok samples carry NaN.
    """
    q = np.ascontiguousarray(q, dtype=float)
    N = q.shape[1]
    o, R = np.empty((N, 3)), np.empty((N, 3, 3))
    res = np.empty(N)
    ok, retry = np.empty(N, dtype=np.bool_), np.empty(N, dtype=np.bool_)
    p0 = float(params[0])
    # Fresh writable copies: a read-only array (the machine's d1, d2) is another type to
    # numba, and the kernel would be compiled twice (10 s each), once per mechanism.
    p1, p2 = (np.array(np.broadcast_to(np.asarray(p, dtype=float), (3,)))
              for p in (tuple(params) + (0.0, 0.0))[1:3])
    link = np.array(np.broadcast_to(np.asarray(link, dtype=float), (3,)))
    side = atlas.family.side
    lower, upper = (np.ascontiguousarray(a.ravel()) for a in (atlas.lower, atlas.upper))
    h, cell_ok = np.ascontiguousarray(atlas.h.ravel()), atlas._cell_ok.ravel()

    def part(a: int, b: int, _: int) -> None:
        _fk(kind, p0, p1, p2, radius, platform, link, atlas._rows, atlas.ok, cell_ok, lower,
            upper, h, atlas.n, atlas.sign, np.ascontiguousarray(q[:, a:b]), side,
            TOL.residual_m2 * side * side, TOL.newton_step_rad, TOL.fast_iterations,
            TOL.hard_iterations, hard_corners, TOL.max_newton_step_rad, TOL.jump_ratio,
            TOL.jump_floor_rad, atlas.curvature, TOL.constraint_m, _UX, _UY, _AX, _AY, o[a:b],
            R[a:b], res[a:b], ok[a:b], retry[a:b])

    in_parts(part, N)
    return o, R, res, ok, retry


#: Fewest samples in a piece of :func:`in_parts` (a batch under twice this runs in one).
PARTS_MIN = 1000


def in_parts(part, N: int, least: int = PARTS_MIN, pieces: int = 8) -> None:
    """part(a, b, k) over [0, N) on threads (the kernels release the interpreter lock), k the
    worker 0, 1, .. (one per core) running it: in about ``pieces`` contiguous pieces per
    worker, each of at least ``least`` items, each worker taking the next piece when it is
    done (the cost of a sample is uneven: FK of a batch is slow where it meets a fold); with
    ``pieces=1``, one piece each.

    A serial kernel split so runs as fast as a parallel loop and compiles in half the time
    (numba's parallel lowering of the FK kernel took 10 s of a fresh install's first run)."""
    n = min(threads(), N // least)
    if n < 2:
        part(0, N, 0)
        return
    m = max(n, min(N // least, n * pieces))
    cuts = np.linspace(0, N, m + 1).astype(np.int64)
    taken = itertools.count()  # next() is atomic under the interpreter lock

    def worker(k: int) -> None:
        if m == n:  # one piece each
            part(int(cuts[k]), int(cuts[k + 1]), k)
            return
        while (i := next(taken)) < m:
            part(int(cuts[i]), int(cuts[i + 1]), k)

    # Worker 0 is this thread: a pool thread takes a while to wake (about a millisecond).
    rest = [_pool().submit(worker, k) for k in range(1, n)]
    worker(0)
    for f in rest:
        f.result()


def threads() -> int:
    return int(numba.config.NUMBA_NUM_THREADS) if numba is not None else 1


_POOL = None
_POOL_LOCK = threading.Lock()


def _forget_pool() -> None:
    """In a forked child: the parent's pool threads do not exist there."""
    global _POOL, _POOL_LOCK
    _POOL, _POOL_LOCK = None, threading.Lock()


os.register_at_fork(after_in_child=_forget_pool)


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(threads(), thread_name_prefix="wscli-kernel")
        return _POOL


def compose(o1, R1, o2l, R2):
    """Compiled superposition; the same as the NumPy expression in Simulator.fk."""
    o2 = np.empty_like(o1)
    R = np.empty_like(R1)
    in_parts(lambda a, b, _: _compose(o1, R1, o2l, R2, o2, R, a, b), len(o1), least=50_000)
    return o2, R


if numba is not None:

    @njit
    def _carry(o2l, R2, t, Q, o, R, start, stop):
        """Inner poses carried into {n11}: o = t + Q o2l, R = Q R2, per sample start .. stop."""
        for i in range(start, stop):
            for a_ in range(3):
                acc = t[a_]
                for b_ in range(3):
                    acc += Q[a_, b_] * o2l[i, b_]
                    s = 0.0
                    for k in range(3):
                        s += Q[a_, k] * R2[i, k, b_]
                    R[i, a_, b_] = s
                o[i, a_] = acc


def carry(o2l, R2, t, Q):
    """Compiled Simulator.on_platform: the same as its NumPy expression."""
    o, R = np.empty_like(o2l), np.empty_like(R2)
    args = tuple(np.ascontiguousarray(a) for a in (o2l, R2, t, Q)) + (o, R)
    in_parts(lambda a, b, _: _carry(*args, a, b), len(o), least=50_000)
    return o, R


if numba is not None:

    @njit
    def _ik_closing(k, t1, side, s2, s3):
        """t_2, t_3 and the closing residual of ik._batch_g for one pose and one t_1."""
        b = k[0] + t1 * k[1]
        t2 = b + s2 * np.sqrt(max(b * b - (k[2] + 2.0 * t1 * k[3] + t1 * t1) + side * side, 0.0))
        b = k[4] + t1 * k[5]
        t3 = b + s3 * np.sqrt(max(b * b - (k[6] + 2.0 * t1 * k[7] + t1 * t1) + side * side, 0.0))
        d2 = (k[8] + t2 * t2 + t3 * t3 + 2.0 * t2 * k[9] - 2.0 * t3 * k[11]
              - 2.0 * t2 * t3 * k[10])
        return t2, t3, d2 - side * side

    @njit
    def _ik_roots(coef, mid, half, side, phi, bisections, out_t, count, start, stop):
        m = phi.shape[0]
        cos_phi = np.empty(m)
        for j in range(m):
            cos_phi[j] = np.cos(phi[j])
        for n in range(start, stop):
            k = coef[n]
            # The closing residual at every sample on the four branches (what _ik_closing
            # gives, term for term): the branches share t_1 and both square roots.
            g = np.empty((4, m))
            for j in range(m):
                t1 = mid[n] + half[n] * cos_phi[j]
                b2 = k[0] + t1 * k[1]
                r2 = np.sqrt(max(b2 * b2 - (k[2] + 2.0 * t1 * k[3] + t1 * t1) + side * side,
                                 0.0))
                b3 = k[4] + t1 * k[5]
                r3 = np.sqrt(max(b3 * b3 - (k[6] + 2.0 * t1 * k[7] + t1 * t1) + side * side,
                                 0.0))
                for branch in range(4):
                    t2 = b2 + (1.0 - 2.0 * (branch // 2)) * r2
                    t3 = b3 + (1.0 - 2.0 * (branch % 2)) * r3
                    g[branch, j] = (k[8] + t2 * t2 + t3 * t3 + 2.0 * t2 * k[9]
                                    - 2.0 * t3 * k[11] - 2.0 * t2 * t3 * k[10]) - side * side
            c = 0
            for branch in range(4):
                s2 = 1.0 - 2.0 * (branch // 2)
                s3 = 1.0 - 2.0 * (branch % 2)
                for j in range(1, m):
                    if np.sign(g[branch, j - 1]) != np.sign(g[branch, j]):
                        a, b, ga = phi[j - 1], phi[j], g[branch, j - 1]
                        for _ in range(bisections):
                            phi_mid = 0.5 * (a + b)
                            gm = _ik_closing(k, mid[n] + half[n] * np.cos(phi_mid), side, s2,
                                             s3)[2]
                            if np.sign(gm) == np.sign(ga):
                                a, ga = phi_mid, gm
                            else:
                                b = phi_mid
                        if c < out_t.shape[1]:
                            t1 = mid[n] + half[n] * np.cos(0.5 * (a + b))
                            t2, t3, _ = _ik_closing(k, t1, side, s2, s3)
                            out_t[n, c, 0], out_t[n, c, 1], out_t[n, c, 2] = t1, t2, t3
                        c += 1
            count[n] = c


def ik_roots(coef, mid, half, side: float, phi, bisections: int, max_roots: int = 32):
    """Compiled root search of ik._batch_candidates for N poses: bracketed roots in t_1 on
    the four branches, bisected. returns (pose index (K,), line parameters (K, 3)); a pose
    with more than ``max_roots`` roots is an error (the S-PM has at most 8 per pose)."""
    N = len(coef)
    out_t = np.empty((N, max_roots, 3))
    count = np.zeros(N, dtype=np.int64)
    args = (np.ascontiguousarray(coef), np.ascontiguousarray(mid), np.ascontiguousarray(half),
            float(side), np.ascontiguousarray(phi), int(bisections), out_t, count)
    in_parts(lambda a, b, _: _ik_roots(*args, a, b), N, least=64)
    if np.any(count > max_roots):
        raise RuntimeError(f"ik_roots: {int(count.max())} roots for one pose")
    rows = np.repeat(np.arange(N), count)
    slot = np.arange(len(rows)) - np.repeat(np.cumsum(count) - count, count)
    return rows, out_t[rows, slot]


if numba is not None:

    @njit
    def _outer_basis(a, b, e1, family, F, Fa, Fb):
        """ik_general.basis (with derivatives) at one (a, b), into F, Fa, Fb (12,) each."""
        ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
        c2a, s2a = ca * ca - sa * sa, 2.0 * sa * ca
        if family == 0:  # turns about horizontal axes: Rx(a) Ry(b) Rx(a)
            k = 1.0 + cb
            F[3], F[4], F[5] = cb, sa * sb, ca * sb
            F[6], F[7], F[8] = sa * sb, ca * ca - sa * sa * cb, -0.5 * s2a * k
            F[9], F[10], F[11] = -ca * sb, 0.5 * s2a * k, -sa * sa + ca * ca * cb
            Fa[3], Fa[4], Fa[5] = 0.0, ca * sb, -sa * sb
            Fa[6], Fa[7], Fa[8] = ca * sb, -s2a * k, -c2a * k
            Fa[9], Fa[10], Fa[11] = sa * sb, c2a * k, -s2a * k
            Fb[3], Fb[4], Fb[5] = -sb, sa * cb, ca * cb
            Fb[6], Fb[7], Fb[8] = sa * cb, sa * sa * sb, 0.5 * s2a * sb
            Fb[9], Fb[10], Fb[11] = -ca * cb, -0.5 * s2a * sb, -ca * ca * sb
        else:  # half-turns: Rx(a) Ry(b) Rx(pi - a)
            F[3], F[4], F[5] = cb, sa * sb, -ca * sb
            F[6], F[7], F[8] = sa * sb, -ca * ca - sa * sa * cb, 0.5 * s2a * (cb - 1.0)
            F[9], F[10], F[11] = -ca * sb, 0.5 * s2a * (cb - 1.0), -sa * sa - ca * ca * cb
            Fa[3], Fa[4], Fa[5] = 0.0, ca * sb, sa * sb
            Fa[6], Fa[7], Fa[8] = ca * sb, s2a * (1.0 - cb), c2a * (cb - 1.0)
            Fa[9], Fa[10], Fa[11] = sa * sb, c2a * (cb - 1.0), -s2a * (1.0 - cb)
            Fb[3], Fb[4], Fb[5] = -sb, sa * cb, -ca * cb
            Fb[6], Fb[7], Fb[8] = sa * cb, sa * sa * sb, -0.5 * s2a * sb
            Fb[9], Fb[10], Fb[11] = -ca * cb, -0.5 * s2a * sb, ca * ca * sb
        s3 = np.sqrt(3.0)
        F[0], Fa[0], Fb[0] = 1.0, 0.0, 0.0
        for G in (F, Fa, Fb):  # X and Y from the plane constraints (ik_general._xy)
            X = -e1 * G[4]
            r1 = 0.25 * s3 * G[3] - 0.25 * G[4] + 0.75 * G[6] - 0.25 * s3 * G[7]
            G[1], G[2] = X, (-2.0 * e1 * r1 - X) / s3
        if family == 0:  # the closed forms (Eq. 16-18), as ik_general.basis
            F[1], F[2] = -e1 * sa * sb, 0.5 * e1 * (ca * ca - sa * sa * cb - cb)
            Fa[1], Fa[2] = -e1 * ca * sb, -0.5 * e1 * s2a * (1.0 + cb)
            Fb[1], Fb[2] = -e1 * sa * cb, 0.5 * e1 * sb * (1.0 + sa * sa)

    @pnjit
    def _outer_roots(PC, Fg, a_nodes, b_nodes, e1, family, tol, steps, max_step, out, count):
        """ik_general.roots per pose: starts at the sign-change cells and at the untouched
        local minima of |g|, Newton, distinct roots into out (N, max, 2)."""
        N = PC.shape[0]
        na, nb = a_nodes.shape[0], b_nodes.shape[0]
        max_roots = out.shape[1]
        for n in prange(N):
            g0 = np.empty((na, nb))
            g1 = np.empty((na, nb))
            for i in range(na):
                for j in range(nb):
                    s0 = 0.0
                    s1 = 0.0
                    for f in range(12):
                        s0 += PC[n, 0, f] * Fg[f, i, j]
                        s1 += PC[n, 1, f] * Fg[f, i, j]
                    g0[i, j], g1[i, j] = s0, s1
            flag = np.zeros((na - 1, nb - 1), dtype=np.bool_)
            starts = np.empty(((na - 1) * (nb - 1) + na * nb, 2))
            k = 0
            for i in range(na - 1):
                for j in range(nb - 1):
                    c0 = ((g0[i, j] > 0) + (g0[i + 1, j] > 0) + (g0[i, j + 1] > 0)
                          + (g0[i + 1, j + 1] > 0))
                    c1 = ((g1[i, j] > 0) + (g1[i + 1, j] > 0) + (g1[i, j + 1] > 0)
                          + (g1[i + 1, j + 1] > 0))
                    if 0 < c0 < 4 and 0 < c1 < 4:
                        flag[i, j] = True
                        starts[k, 0] = 0.5 * (a_nodes[i] + a_nodes[i + 1])
                        starts[k, 1] = 0.5 * (b_nodes[j] + b_nodes[j + 1])
                        k += 1
            for i in range(1, na - 1):
                for j in range(1, nb - 1):
                    if flag[i - 1, j - 1] or flag[i - 1, j] or flag[i, j - 1] or flag[i, j]:
                        continue
                    v = g0[i, j] * g0[i, j] + g1[i, j] * g1[i, j]
                    low = True
                    for di in range(-1, 2):
                        for dj in range(-1, 2):
                            if (di != 0 or dj != 0) and not (
                                    v < g0[i + di, j + dj] ** 2 + g1[i + di, j + dj] ** 2):
                                low = False
                    if low:
                        starts[k, 0], starts[k, 1] = a_nodes[i], b_nodes[j]
                        k += 1
            F = np.empty(12)
            Fa = np.empty(12)
            Fb = np.empty(12)
            found = 0
            for s in range(k):
                a, b = starts[s, 0], starts[s, 1]
                ok = False
                for _ in range(steps + 1):
                    _outer_basis(a, b, e1, family, F, Fa, Fb)
                    r0 = r1 = a0 = a1 = b0 = b1 = 0.0
                    for f in range(12):
                        r0 += PC[n, 0, f] * F[f]
                        r1 += PC[n, 1, f] * F[f]
                        a0 += PC[n, 0, f] * Fa[f]
                        a1 += PC[n, 1, f] * Fa[f]
                        b0 += PC[n, 0, f] * Fb[f]
                        b1 += PC[n, 1, f] * Fb[f]
                    if abs(r0) < tol and abs(r1) < tol:
                        ok = True
                        break
                    det = a0 * b1 - b0 * a1
                    da = (b1 * r0 - b0 * r1) / det
                    db = (a0 * r1 - a1 * r0) / det
                    if not (np.isfinite(da) and np.isfinite(db)):
                        break
                    big = max(abs(da), abs(db))
                    scale = max_step / big if big > max_step else 1.0
                    a -= scale * da
                    b -= scale * db
                if not ok:
                    continue
                new = True
                for r in range(min(found, max_roots)):
                    if abs(out[n, r, 0] - a) < 1e-9 and abs(out[n, r, 1] - b) < 1e-9:
                        new = False
                if new:
                    if found < max_roots:
                        out[n, found, 0], out[n, found, 1] = a, b
                    found += 1
            count[n] = found


if numba is not None:

    @njit
    def _best_heights(F, o2, R, E1, d1, d2, e1, E2, e2, Q, t, lower, upper, radial,
                      fractions, counts, reach, best, value, start, stop):
        """ik_general.best_heights for the roots start .. stop: F (K, 12) the outer family's
        basis at each root, o2 (K, 3), R (K, 3, 3) its pose; fractions (passes, S) the
        linspace(0, 1, counts[p]) of each pass. Into best, value (K,)."""
        span = upper - lower
        q = np.empty(6)
        R1, R20, o20 = np.empty((3, 3)), np.empty((3, 3)), np.empty(3)
        # Per leg, what does not depend on Z: the radius of B_1j, its height above the
        # platform's, and B_2j - A_2j but for A_2j's height (the same products and sums as
        # at each height, so the same numbers).
        legs = np.empty((6, 3))
        rho, bz0, az0, wx, wy, b2z = legs[0], legs[1], legs[2], legs[3], legs[4], legs[5]
        for k in range(start, stop):
            for i in range(3):
                for j in range(3):
                    R1[i, j] = F[k, 3 + 3 * i + j]
            for i in range(3):
                for j in range(3):
                    R20[i, j] = R1[i, 0] * Q[0, j] + R1[i, 1] * Q[1, j] + R1[i, 2] * Q[2, j]
                o20[i] = R1[i, 0] * t[0] + R1[i, 1] * t[1] + R1[i, 2] * t[2]
            o20[0] += F[k, 1]
            o20[1] += F[k, 2]
            for j in range(3):
                ux, uy = radial[j, 0], radial[j, 1]
                bx = F[k, 1] + e1 * (R1[0, 0] * ux + R1[0, 1] * uy)
                by = F[k, 2] + e1 * (R1[1, 0] * ux + R1[1, 1] * uy)
                rho[j] = bx * ux + by * uy
                bz0[j] = e1 * (R1[2, 0] * ux + R1[2, 1] * uy)
                ax = o20[0] + E2 * (R20[0, 0] * ux + R20[0, 1] * uy)
                ay = o20[1] + E2 * (R20[1, 0] * ux + R20[1, 1] * uy)
                az0[j] = E2 * (R20[2, 0] * ux + R20[2, 1] * uy)
                wx[j] = o2[k, 0] + e2 * (R[k, 0, 0] * ux + R[k, 0, 1] * uy) - ax
                wy[j] = o2[k, 1] + e2 * (R[k, 1, 0] * ux + R[k, 1, 1] * uy) - ay
                b2z[j] = o2[k, 2] + e2 * (R[k, 2, 0] * ux + R[k, 2, 1] * uy)
            lo, hi = -reach, reach
            z_best, v_best = np.nan, -np.inf
            for p in range(counts.shape[0]):
                n = counts[p]
                k_best, v_best = -1, -np.inf
                for s in range(n):
                    Z = lo + (hi - lo) * fractions[p, s]
                    ok = True
                    for j in range(3):
                        bz = Z + bz0[j]
                        L = np.hypot(E1 - rho[j], bz)
                        c = (d1[j] * d1[j] + L * L - d2[j] * d2[j]) / (2.0 * d1[j] * L)
                        if not abs(c) <= 1.0:
                            ok = False
                            break
                        q[j] = np.arctan2(bz, E1 - rho[j]) + np.arccos(c)
                        wz = b2z[j] - (o20[2] + Z + az0[j])
                        q[3 + j] = np.sqrt(wx[j] * wx[j] + wy[j] * wy[j] + wz * wz)
                    if not ok:
                        continue
                    v = np.inf
                    for i in range(6):
                        v = min(v, min(q[i] - lower[i], upper[i] - q[i]) / span[i])
                    if v > v_best:
                        k_best, v_best = s, v
                step = (hi - lo) / (n - 1)
                if k_best < 0:  # no height reaches: the interval stays, the best is unset
                    z_best = np.nan
                    continue
                z_best = lo + (hi - lo) * fractions[p, k_best]
                lo, hi = z_best - step, z_best + step
            best[k], value[k] = z_best, v_best


def best_heights(F, o2, R, m, passes, reach: float):
    """Compiled ik_general.best_heights from the basis F (K, 12) at the roots: (Z (K,),
    margin (K,)), split over the cores."""
    K = len(F)
    best, value = np.empty(K), np.empty(K)
    width = max(passes)
    fractions = np.zeros((len(passes), width))
    for p, n in enumerate(passes):
        fractions[p, :n] = np.linspace(0.0, 1.0, n)
    args = (np.ascontiguousarray(F, dtype=np.float64), np.ascontiguousarray(o2, dtype=np.float64),
            np.ascontiguousarray(R, dtype=np.float64), float(m.E1),
            np.ascontiguousarray(m.d1, dtype=np.float64),
            np.ascontiguousarray(m.d2, dtype=np.float64), float(m.e1), float(m.E2),
            float(m.e2), np.ascontiguousarray(m.inner_base_rotation, dtype=np.float64),
            np.ascontiguousarray(m.inner_base_offset, dtype=np.float64),
            np.ascontiguousarray(m.lower, dtype=np.float64),
            np.ascontiguousarray(m.upper, dtype=np.float64),
            np.ascontiguousarray(RADIAL, dtype=np.float64), fractions,
            np.asarray(passes, dtype=np.int64), float(reach), best, value)
    in_parts(lambda a, b, _: _best_heights(*args, a, b), K, least=64)
    return best, value


if numba is not None:

    @njit
    def _polish(t, p0, d, side, steps, out, start, stop):
        """ik._batch_polish for candidates start .. stop, into out (K, 3): Newton on the
        three distance equations, each sum and product as NumPy makes it there."""
        P = np.empty((3, 3))
        F, a, b = np.empty(3), np.empty(3), np.empty(3)
        side2 = side * side
        for k in range(start, stop):
            t0, t1, t2 = t[k, 0], t[k, 1], t[k, 2]
            for _ in range(steps):
                for j in range(3):
                    tj = (t0, t1, t2)[j]
                    for x in range(3):
                        P[j, x] = p0[k, j, x] + tj * d[k, j, x]
                for m in range(3):
                    i, j = m, (m + 1) % 3
                    e0, e1, e2 = P[i, 0] - P[j, 0], P[i, 1] - P[j, 1], P[i, 2] - P[j, 2]
                    F[m] = ((e0 * e0 + e1 * e1) + e2 * e2) - side2
                    a[m] = 2.0 * ((e0 * d[k, i, 0] + e1 * d[k, i, 1]) + e2 * d[k, i, 2])
                    b[m] = -2.0 * ((e0 * d[k, j, 0] + e1 * d[k, j, 1]) + e2 * d[k, j, 2])
                det = a[0] * a[1] * a[2] + b[0] * b[1] * b[2]
                if abs(det) > 1e-300:  # else a double root: the candidate stays as it is
                    inv = 1.0 / det
                    s0 = (a[1] * a[2] * F[0] - b[0] * a[2] * F[1] + b[0] * b[1] * F[2]) * inv
                    s1 = (b[1] * b[2] * F[0] + a[0] * a[2] * F[1] - a[0] * b[1] * F[2]) * inv
                    s2 = (b[0] * b[2] * F[1] - a[1] * b[2] * F[0] + a[0] * a[1] * F[2]) * inv
                    t0, t1, t2 = t0 - s0, t1 - s1, t2 - s2
            out[k, 0], out[k, 1], out[k, 2] = t0, t1, t2


def polish(t, p0, d, side: float, steps: int):
    """Compiled ik._batch_polish: (K, 3) line parameters after ``steps`` Newton steps."""
    out = np.empty((len(t), 3))
    args = (np.ascontiguousarray(t, dtype=np.float64), np.ascontiguousarray(p0, dtype=np.float64),
            np.ascontiguousarray(d, dtype=np.float64), float(side), int(steps), out)
    in_parts(lambda a, b, _: _polish(*args, a, b), len(t), least=2000)
    return out


def outer_roots(PC, grid, e1: float, tol: float, steps: int, max_step: float,
                max_roots: int = 64):
    """Compiled ik_general.roots: (pose index (K,), a (K,), b (K,))."""
    N = len(PC)
    out = np.empty((N, max_roots, 2))
    count = np.zeros(N, dtype=np.int64)
    _outer_roots(np.ascontiguousarray(PC, dtype=np.float64), np.ascontiguousarray(grid.F),
                 np.ascontiguousarray(grid.a), np.ascontiguousarray(grid.b), float(e1),
                 int(grid.family), float(tol), int(steps), float(max_step), out, count)
    if np.any(count > max_roots):
        raise RuntimeError(f"outer_roots: {int(count.max())} roots for one pose")
    rows = np.repeat(np.arange(N), count)
    slot = np.arange(len(rows)) - np.repeat(np.cumsum(count) - count, count)
    return rows, out[rows, slot, 0], out[rows, slot, 1]
