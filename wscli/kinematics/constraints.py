"""The real machine's joint stops, solid bodies and floor (DESIGN.md s.8), as margins over
(N, ...) batches of configurations: a margin >= 0 holds the constraint, < 0 violates it.

* Joint angles from the joint positions:
  - RRS spherical at B_1j: the angle between the upper-link direction (B_1j - C_1j)/d2 in
    {n11} and its socket axis (that direction at home);
  - SPR spherical at A_2j: the angle between the leg direction (B_2j - A_2j)/r in {n20} and
    its socket axis (that direction at home);
  - RRS elbow: the interior angle at C_1j between C_1j -> A_1j and C_1j -> B_1j;
  - SPR revolute at B_2j: the signed angle about R R_j from the chair's z axis to the leg
    direction B_2j -> A_2j, less its home value.
* Bodies are capsules (a segment and a radius): RRS lower A_1j - C_1j, RRS upper C_1j -
  B_1j, SPR cylinder A_2j -> A_2j + L_c delta, SPR piston B_2j - L_p delta -> B_2j (delta the
  unit leg direction A_2j -> B_2j), and the chair, a box or a closed mesh fixed in {n21}.
  The clearance of a pair is the distance between their cores less both radii; pairs joined
  at a common joint are exempt. Capsule pairs use the closest points of two segments
  (Ericson, Real-Time Collision Detection, 5.1.9), a capsule and the chair box a golden-
  section search of the box's signed distance along the segment (convex), a capsule and a
  chair mesh python-fcl (:mod:`wscli.kinematics.chair_mesh`).
* Floor: the lowest point of every moving body but the RRS lower links at or above floor_z.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wscli.geometry import AXES, RADIAL, Machine
from wscli.kinematics.batch import in_parts
from wscli.kinematics.mechanisms import elbow_points

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency
    numba = None
#: Fewest configurations in a piece of a kernel split over threads (``batch.in_parts``).
_LEAST = 64

#: The kinds of constraint, in the order reports list them.
KINDS = ("rrs_spherical", "spr_spherical", "elbow", "spr_revolute", "interference", "chair",
         "floor")
LABELS = {"rrs_spherical": "RRS spherical joints", "spr_spherical": "SPR spherical joints",
          "elbow": "RRS elbows", "spr_revolute": "SPR revolutes",
          "interference": "link interference", "chair": "chair interference",
          "floor": "floor"}
#: Capsule bodies, legs 1-3 each: index = 3 * body + leg.
BODIES = ("rrs_lower", "rrs_upper", "spr_cylinder", "spr_piston")
#: Clearances far above every limit are not computed exactly: a bounding-sphere test returns
#: a lower bound, clipped to this [m].
CLEARANCE_CAP = 0.25
#: Golden-section iterations of the capsule-box distance: the closest point to
#: 0.618^22 ~ 2.5e-5 of the segment's length (the distance, flat at its least, far closer).
_GOLDEN_STEPS = 22


@dataclass(frozen=True)
class Hardware:
    """A design's constraints in SI units (radians, metres), with the home values that
    define the sockets. Limits that a design leaves out are None."""

    rrs_spherical_max: float | None
    spr_spherical_max: float | None
    elbow: tuple[float, float] | None
    spr_revolute: tuple[float, float] | None
    radius: np.ndarray  # (15,) capsule radii, index 3 * body + leg, 12 + leg outside pistons
    cylinder_length: np.ndarray  # (3,)
    piston_length: np.ndarray  # (3,)
    bodies: bool  # interference is checked
    box_half: np.ndarray | None  # (3,) chair box half edges, in {n21}
    box_centre: np.ndarray | None  # (3,)
    chair_mesh: object | None  # trimesh.Trimesh in {n21}
    min_clearance: float
    floor_z: float | None
    rrs_socket: np.ndarray = field(repr=False)  # (3, 3) socket axes in {n11}, leg-major
    spr_socket: np.ndarray = field(repr=False)  # (3, 3) in {n20}
    revolute_home: np.ndarray = field(repr=False)  # (3,) [rad]
    pairs: np.ndarray = field(repr=False)  # (P, 2) capsule pairs checked
    chair_pairs: np.ndarray = field(repr=False)  # (Pc,) capsules checked against the chair

    @property
    def kinds(self) -> list[str]:
        """The kinds this design checks."""
        out = []
        if self.rrs_spherical_max is not None:
            out.append("rrs_spherical")
        if self.spr_spherical_max is not None:
            out.append("spr_spherical")
        if self.elbow is not None:
            out.append("elbow")
        if self.spr_revolute is not None:
            out.append("spr_revolute")
        if self.bodies:
            out.append("interference")
        if self.has_chair:
            out.append("chair")
        if self.floor_z is not None:
            out.append("floor")
        return out

    @property
    def has_chair(self) -> bool:
        return self.box_half is not None or self.chair_mesh is not None


def _body_name(a: int) -> str:
    if a >= 12:
        return f"spr_piston_{a - 11} (outside its cylinder)"
    return f"{BODIES[a // 3]}_{a % 3 + 1}"


def pair_name(a: int, b: int) -> str:
    """'rrs_upper_1/spr_cylinder_2' for capsule indices a, b."""
    return f"{_body_name(a)}/{_body_name(b)}"


def _pairs(shared: bool, shielded: bool) -> np.ndarray:
    """Capsule pairs not joined at a common joint: a leg's lower and upper links (elbow), its
    cylinder and piston (prismatic), and, where A_2j = B_1j, its upper link and cylinder.

    A body exempt from a leg's cylinder (its upper link at a shared joint) meets that leg's
    piston only where the piston leaves the cylinder: inside, the cylinder (no thinner,
    ``shielded``) encloses it, and the two overlap at their common joint by construction.
    Such a pair is tested against the piston's outside part, capsule 12 + j."""
    joined = set()
    for j in range(3):
        joined |= {(j, 3 + j), (6 + j, 9 + j)}
        if shared:
            joined.add((3 + j, 6 + j))
    out = []
    for a in range(12):
        for b in range(a + 1, 12):
            if (a, b) in joined:
                continue
            j = b - 9
            if shielded and b >= 9 and (a, 6 + j) in joined:
                b = 12 + j
            out.append((a, b))
    return np.array(out, dtype=np.int64)


# -- joint positions --------------------------------------------------------------------------


@dataclass(frozen=True)
class Joints:
    """Joint centres of N configurations in {n10}, (N, 3 legs, 3): A1 (fixed), C1, B1, A2,
    B2; the frames R1 ({n11}), Rb ({n20}) and R ({n21}), (N, 3, 3), and o2 (N, 3)."""

    A1: np.ndarray
    C1: np.ndarray
    B1: np.ndarray
    A2: np.ndarray
    B2: np.ndarray
    R1: np.ndarray
    Rb: np.ndarray
    R: np.ndarray
    o2: np.ndarray


def joints(m: Machine, q: np.ndarray, fk) -> Joints:
    """The joints of configurations q (N, 6) from their forward kinematics ``fk`` (Eq. 3a,
    3b, 14; B_1j = o1 + R1 e1 u_j, A_2j = o1 + R1 (t + Q E2 u_j), B_2j = o2 + R e2 u_j)."""
    q = np.asarray(q, float)
    N = len(q)
    A1 = np.broadcast_to(m.E1 * RADIAL, (N, 3, 3))
    C1 = elbow_points(m, q[:, :3])
    o1, R1 = fk.outer.o, fk.outer.R
    Q, t = m.inner_base_rotation, m.inner_base_offset
    Rb = R1 @ Q
    B1 = o1[:, None, :] + m.e1 * RADIAL @ np.swapaxes(R1, 1, 2)
    A2 = (o1 + np.einsum("nij,j->ni", R1, t))[:, None, :] + m.E2 * RADIAL @ np.swapaxes(Rb, 1, 2)
    B2 = fk.o2[:, None, :] + m.e2 * RADIAL @ np.swapaxes(fk.R, 1, 2)
    return Joints(A1, C1, B1, A2, B2, R1, Rb, fk.R, fk.o2)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _in_frame(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3, 3) leg-major vectors v expressed in frames R (N, 3, 3): R^T v."""
    return v @ R


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors along the last axis (atan2 form: accurate near 0 and pi)."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def _upper_direction(J: Joints) -> np.ndarray:
    return _in_frame(J.R1, _unit(J.B1 - J.C1))


def _leg_direction(J: Joints) -> np.ndarray:
    return _unit(J.B2 - J.A2)


def _revolute(J: Joints) -> np.ndarray:
    """Signed angle about R R_j from the chair's z axis to B_2j -> A_2j (N, 3) [rad]."""
    axis = AXES @ np.swapaxes(J.R, 1, 2)  # (N, 3, 3): R R_j per leg
    z = np.broadcast_to(J.R[:, None, :, 2], axis.shape)
    back = -_leg_direction(J)
    return np.arctan2(np.sum(axis * np.cross(z, back), axis=-1), np.sum(z * back, axis=-1))


def joint_angles(hw: Hardware | None, J: Joints) -> dict[str, np.ndarray]:
    """Every joint angle (N, 3) [rad]: rrs_spherical, spr_spherical, elbow, spr_revolute
    (the sockets and the revolute zero from ``hw``, or from this batch's first
    configuration when hw is None)."""
    up = _upper_direction(J)
    leg = _in_frame(J.Rb, _leg_direction(J))
    rev = _revolute(J)
    rrs_socket = up[0] if hw is None else hw.rrs_socket
    spr_socket = leg[0] if hw is None else hw.spr_socket
    rev0 = rev[0] if hw is None else hw.revolute_home
    elbow = _angle(_unit(J.A1 - J.C1), _unit(J.B1 - J.C1))
    return {"rrs_spherical": _angle(up, rrs_socket[None]),
            "spr_spherical": _angle(leg, spr_socket[None]),
            "elbow": elbow,
            "spr_revolute": np.angle(np.exp(1j * (rev - rev0[None])))}


def capsules(hw: Hardware, J: Joints) -> tuple[np.ndarray, np.ndarray]:
    """Segment ends (N, 15, 3) each: index 3 * body + leg (:data:`BODIES`), then 12 + leg the
    part of each piston outside its cylinder (a point at B_2j if none is)."""
    delta = _leg_direction(J)
    length = np.linalg.norm(J.B2 - J.A2, axis=-1)
    outside = np.clip(length - hw.cylinder_length[None], 0.0, hw.piston_length[None])
    start = np.concatenate([J.A1, J.C1, J.A2, J.B2 - hw.piston_length[None, :, None] * delta,
                            J.B2 - outside[..., None] * delta], axis=1)
    end = np.concatenate([J.C1, J.B1, J.A2 + hw.cylinder_length[None, :, None] * delta, J.B2,
                          J.B2], axis=1)
    return np.ascontiguousarray(start), np.ascontiguousarray(end)


# -- distances --------------------------------------------------------------------------------


def _clamp01(x):
    return min(max(x, 0.0), 1.0)


# The distance helpers take numbers, not arrays: a compiled call that passes an array counts a
# reference to it (two atomic operations), and the kernels below call them for each capsule
# pair of each configuration, and for each step of a golden section. Only _box_clearance
# takes a configuration's rows, once per chair pair, for the transform into the box frame.


def _segments(s1x, s1y, s1z, e1x, e1y, e1z, s2x, s2y, s2z, e2x, e2y, e2z):
    """Distance between the segments s1-e1 and s2-e2, by their closest points (Ericson
    5.1.9)."""
    d1x, d1y, d1z = e1x - s1x, e1y - s1y, e1z - s1z
    d2x, d2y, d2z = e2x - s2x, e2y - s2y, e2z - s2z
    rx, ry, rz = s1x - s2x, s1y - s2y, s1z - s2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-18
    if a <= eps and e <= eps:
        s, t = 0.0, 0.0
    elif a <= eps:
        s, t = 0.0, _clamp01(f / e)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= eps:
            s, t = _clamp01(-c / a), 0.0
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            s = _clamp01((b * f - c * e) / denom) if denom > eps * a * e else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = _clamp01(-c / a), 0.0
            elif t > 1.0:
                s, t = _clamp01((b - c) / a), 1.0
    dx = rx + d1x * s - d2x * t
    dy = ry + d1y * s - d2y * t
    dz = rz + d1z * s - d2z * t
    return np.sqrt(dx * dx + dy * dy + dz * dz)


def _box_signed(px, py, pz, hx, hy, hz):
    """Signed distance of a point from the box |x| <= h centred at the origin."""
    ax, ay, az = abs(px) - hx, abs(py) - hy, abs(pz) - hz
    ox, oy, oz = max(ax, 0.0), max(ay, 0.0), max(az, 0.0)
    return np.sqrt(ox * ox + oy * oy + oz * oz) + min(max(ax, max(ay, az)), 0.0)


def _box_along(px, py, pz, qx, qy, qz, t, hx, hy, hz):
    """Signed box distance of the point p + t (q - p)."""
    return _box_signed(px + t * (qx - px), py + t * (qy - py), pz + t * (qz - pz), hx, hy, hz)


def _segment_box(px, py, pz, qx, qy, qz, hx, hy, hz, steps):
    """Least signed distance from the box (half edges h) of a point on segment p-q (both in
    the box frame): convex along the segment, so a golden-section search finds it."""
    g = 0.6180339887498949
    lo, hi = 0.0, 1.0
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1 = _box_along(px, py, pz, qx, qy, qz, x1, hx, hy, hz)
    f2 = _box_along(px, py, pz, qx, qy, qz, x2, hx, hy, hz)
    for _ in range(steps):
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = _box_along(px, py, pz, qx, qy, qz, x1, hx, hy, hz)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = _box_along(px, py, pz, qx, qy, qz, x2, hx, hy, hz)
    return min(min(f1, f2), min(_box_along(px, py, pz, qx, qy, qz, 0.0, hx, hy, hz),
                                _box_along(px, py, pz, qx, qy, qz, 1.0, hx, hy, hz)))


def _capsules(sax, say, saz, eax, eay, eaz, sbx, sby, sbz, ebx, eby, ebz, ra, rb, cap):
    """Clearance of the capsules s_a-e_a (radius ra) and s_b-e_b (rb): the core distance less
    both radii, at most cap; pairs whose bounding spheres are farther apart than cap are not
    measured (their lower bound, clipped, is cap)."""
    mx = 0.5 * (sax + eax - sbx - ebx)
    my = 0.5 * (say + eay - sby - eby)
    mz = 0.5 * (saz + eaz - sbz - ebz)
    la = 0.5 * np.sqrt((eax - sax) ** 2 + (eay - say) ** 2 + (eaz - saz) ** 2)
    lb = 0.5 * np.sqrt((ebx - sbx) ** 2 + (eby - sby) ** 2 + (ebz - sbz) ** 2)
    if np.sqrt(mx * mx + my * my + mz * mz) - la - lb - ra - rb >= cap:
        return cap
    return min(_segments(sax, say, saz, eax, eay, eaz, sbx, sby, sbz, ebx, eby, ebz)
               - ra - rb, cap)


def _box_clearance(S, E, a, o2, R, box, radius, cap, steps, p, q):
    """Clearance of capsule a of one configuration (ends S, E (15, 3)) from the chair box
    (box: centre, half edges (6,) in {n21}; the chair frame o2 (3,), R (3, 3)), at most cap;
    p, q (3,) scratch for the segment in the box frame."""
    for i in range(3):  # into the box frame: R^T (x - o2) - centre
        p[i] = -box[i]
        q[i] = -box[i]
        for j in range(3):
            p[i] += R[j, i] * (S[a, j] - o2[j])
            q[i] += R[j, i] * (E[a, j] - o2[j])
    return _box_capsule(p[0], p[1], p[2], q[0], q[1], q[2], box[3], box[4], box[5], radius[a],
                        cap, steps)


def _box_capsule(px, py, pz, qx, qy, qz, hx, hy, hz, radius, cap, steps):
    """Clearance from the box (half edges h, centred at the origin) of the capsule p-q of
    this radius, at most cap."""
    mid = np.sqrt((0.5 * (px + qx)) ** 2 + (0.5 * (py + qy)) ** 2 + (0.5 * (pz + qz)) ** 2)
    half_len = 0.5 * np.sqrt((qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2)
    reach = np.sqrt(hx ** 2 + hy ** 2 + hz ** 2)
    if mid - half_len - reach - radius >= cap:
        return cap
    return min(_segment_box(px, py, pz, qx, qy, qz, hx, hy, hz, steps) - radius, cap)


def _clearances_of(start, end, radius, pairs, cap, out, lo, hi):
    """out[n, k] = :func:`_capsules` of capsule pair k (P, 2) of configuration n (ends start,
    end (N, 15, 3)), for n = lo .. hi."""
    for n in range(lo, hi):
        for k in range(pairs.shape[0]):
            a, b = pairs[k, 0], pairs[k, 1]
            out[n, k] = _capsules(start[n, a, 0], start[n, a, 1], start[n, a, 2],
                                  end[n, a, 0], end[n, a, 1], end[n, a, 2],
                                  start[n, b, 0], start[n, b, 1], start[n, b, 2],
                                  end[n, b, 0], end[n, b, 1], end[n, b, 2],
                                  radius[a], radius[b], cap)


def _chair_clearances_of(start, end, radius, which, o2, R, box, cap, steps, out, lo, hi):
    """out[n, k] = :func:`_box_clearance` of capsule which[k], for n = lo .. hi."""
    for n in range(lo, hi):
        p = np.empty(3)
        q = np.empty(3)
        for k in range(which.shape[0]):
            out[n, k] = _box_clearance(start[n], end[n], which[k], o2[n], R[n], box, radius,
                                       cap, steps, p, q)


def _wrap(a):
    """An angle into (-pi, pi]."""
    return a - 2.0 * np.pi * np.floor((a + np.pi) / (2.0 * np.pi))


def _angle3(ax, ay, az, bx, by, bz):
    """Angle between two unit 3-vectors a and b (atan2 form)."""
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    return np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), ax * bx + ay * by + az * bz)


def _fused(theta, o1, R1, o2, R, geo, Q, t, radial, axes, rrs_socket, spr_socket, rev0,
           limits, radius, cyl, pis, pairs, chair_pairs, box, corners, flags, cap, steps,
           out, lo, hi):
    """Every margin of the flagged kinds (KINDS order: 3 RRS spherical, 3 SPR spherical,
    3 elbows, 3 SPR revolutes, the capsule pairs, the chair pairs, the floor's bodies) for
    each configuration: the joints, angles and capsules of :func:`joints`,
    :func:`joint_angles` and :func:`capsules` in one pass.

    geo = (E1, e1, E2, e2, d1_1, d1_2, d1_3); limits = (rrs max, spr max, elbow lo, hi,
    revolute lo, hi, min clearance, floor z); box = (centre, half) (6,) or empty. For the
    configurations lo .. hi."""
    E1, e1, E2, e2 = geo[0], geo[1], geo[2], geo[3]
    # Scratch, every entry written for each configuration before it is read (allocated per
    # configuration, these ten arrays took a fifth of the kernel's time).
    S = np.empty((1, 15, 3))
    E = np.empty((1, 15, 3))
    C1 = np.empty((3, 3))
    B1 = np.empty((3, 3))
    A2 = np.empty((3, 3))
    B2 = np.empty((3, 3))
    d = np.empty((3, 3))
    Rb = np.empty((3, 3))
    v = np.empty(3)
    w = np.empty(3)
    for n in range(lo, hi):
        for i in range(3):
            for k in range(3):
                Rb[i, k] = R1[n, i, 0] * Q[0, k] + R1[n, i, 1] * Q[1, k] + R1[n, i, 2] * Q[2, k]
        for j in range(3):
            c, sn = np.cos(theta[n, j]), np.sin(theta[n, j])
            rho = E1 - geo[4 + j] * c
            C1[j, 0], C1[j, 1], C1[j, 2] = rho * radial[j, 0], rho * radial[j, 1], geo[4 + j] * sn
            for i in range(3):
                B1[j, i] = o1[n, i] + e1 * (R1[n, i, 0] * radial[j, 0] + R1[n, i, 1] * radial[j, 1])
                A2[j, i] = o1[n, i] + R1[n, i, 0] * t[0] + R1[n, i, 1] * t[1] + R1[n, i, 2] * t[2] \
                    + E2 * (Rb[i, 0] * radial[j, 0] + Rb[i, 1] * radial[j, 1])
                B2[j, i] = o2[n, i] + e2 * (R[n, i, 0] * radial[j, 0] + R[n, i, 1] * radial[j, 1])
            ln = np.sqrt((B2[j, 0] - A2[j, 0]) ** 2 + (B2[j, 1] - A2[j, 1]) ** 2
                         + (B2[j, 2] - A2[j, 2]) ** 2)
            for i in range(3):
                d[j, i] = (B2[j, i] - A2[j, i]) / ln
        col = 0
        if flags[0]:  # RRS spherical: the upper link in {n11} against its socket
            for j in range(3):
                lu = np.sqrt((B1[j, 0] - C1[j, 0]) ** 2 + (B1[j, 1] - C1[j, 1]) ** 2
                             + (B1[j, 2] - C1[j, 2]) ** 2)
                for k in range(3):
                    v[k] = ((B1[j, 0] - C1[j, 0]) * R1[n, 0, k]
                            + (B1[j, 1] - C1[j, 1]) * R1[n, 1, k]
                            + (B1[j, 2] - C1[j, 2]) * R1[n, 2, k]) / lu
                out[n, col] = limits[0] - _angle3(v[0], v[1], v[2], rrs_socket[j, 0],
                                                  rrs_socket[j, 1], rrs_socket[j, 2])
                col += 1
        if flags[1]:  # SPR spherical: the leg in {n20} against its socket
            for j in range(3):
                for k in range(3):
                    v[k] = d[j, 0] * Rb[0, k] + d[j, 1] * Rb[1, k] + d[j, 2] * Rb[2, k]
                out[n, col] = limits[1] - _angle3(v[0], v[1], v[2], spr_socket[j, 0],
                                                  spr_socket[j, 1], spr_socket[j, 2])
                col += 1
        if flags[2]:  # elbow: the interior angle at C_1j
            for j in range(3):
                la = np.sqrt((E1 * radial[j, 0] - C1[j, 0]) ** 2
                             + (E1 * radial[j, 1] - C1[j, 1]) ** 2 + C1[j, 2] ** 2)
                lb = np.sqrt((B1[j, 0] - C1[j, 0]) ** 2 + (B1[j, 1] - C1[j, 1]) ** 2
                             + (B1[j, 2] - C1[j, 2]) ** 2)
                v[0], v[1], v[2] = ((E1 * radial[j, 0] - C1[j, 0]) / la,
                                    (E1 * radial[j, 1] - C1[j, 1]) / la, -C1[j, 2] / la)
                w[0], w[1], w[2] = ((B1[j, 0] - C1[j, 0]) / lb, (B1[j, 1] - C1[j, 1]) / lb,
                                    (B1[j, 2] - C1[j, 2]) / lb)
                a = _angle3(v[0], v[1], v[2], w[0], w[1], w[2])
                out[n, col] = min(a - limits[2], limits[3] - a)
                col += 1
        if flags[3]:  # SPR revolute: about R R_j, from the chair's z axis to B_2j -> A_2j
            for j in range(3):
                for i in range(3):
                    v[i] = R[n, i, 0] * axes[j, 0] + R[n, i, 1] * axes[j, 1]
                zx, zy, zz = R[n, 0, 2], R[n, 1, 2], R[n, 2, 2]
                bx, by, bz = -d[j, 0], -d[j, 1], -d[j, 2]
                cx, cy, cz = zy * bz - zz * by, zz * bx - zx * bz, zx * by - zy * bx
                a = _wrap(np.arctan2(v[0] * cx + v[1] * cy + v[2] * cz, zx * bx + zy * by + zz * bz)
                          - rev0[j])
                out[n, col] = min(a - limits[4], limits[5] - a)
                col += 1
        if flags[4] or flags[5] or flags[6]:
            for j in range(3):
                ln = np.sqrt((B2[j, 0] - A2[j, 0]) ** 2 + (B2[j, 1] - A2[j, 1]) ** 2
                             + (B2[j, 2] - A2[j, 2]) ** 2)
                outside = min(max(ln - cyl[j], 0.0), pis[j])
                for i in range(3):
                    S[0, j, i], E[0, j, i] = E1 * radial[j, i], C1[j, i]
                    S[0, 3 + j, i], E[0, 3 + j, i] = C1[j, i], B1[j, i]
                    S[0, 6 + j, i], E[0, 6 + j, i] = A2[j, i], A2[j, i] + cyl[j] * d[j, i]
                    S[0, 9 + j, i], E[0, 9 + j, i] = B2[j, i] - pis[j] * d[j, i], B2[j, i]
                    S[0, 12 + j, i], E[0, 12 + j, i] = B2[j, i] - outside * d[j, i], B2[j, i]
        if flags[4]:
            for k in range(pairs.shape[0]):
                ka, kb = pairs[k, 0], pairs[k, 1]
                out[n, col] = _capsules(S[0, ka, 0], S[0, ka, 1], S[0, ka, 2], E[0, ka, 0],
                                        E[0, ka, 1], E[0, ka, 2], S[0, kb, 0], S[0, kb, 1],
                                        S[0, kb, 2], E[0, kb, 0], E[0, kb, 1], E[0, kb, 2],
                                        radius[ka], radius[kb], cap) - limits[6]
                col += 1
        if flags[5] and box.shape[0] == 6:
            for k in range(chair_pairs.shape[0]):
                out[n, col] = _box_clearance(S[0], E[0], chair_pairs[k], o2[n], R[n], box,
                                             radius, cap, steps, v, w) - limits[6]
                col += 1
        elif flags[5]:
            col += chair_pairs.shape[0]  # a mesh chair: filled by fcl afterwards
        if flags[6]:
            for a in range(3, 12):
                out[n, col] = min(S[0, a, 2], E[0, a, 2]) - radius[a] - limits[7]
                col += 1
            if corners.shape[0]:
                low = np.inf
                for k in range(corners.shape[0]):
                    z = o2[n, 2] + R[n, 2, 0] * corners[k, 0] + R[n, 2, 1] * corners[k, 1] \
                        + R[n, 2, 2] * corners[k, 2]
                    low = min(low, z)
                out[n, col] = low - limits[7]
                col += 1


if numba is not None:
    _jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    _clamp01 = _jit(_clamp01)
    _segments = _jit(_segments)
    _box_signed = _jit(_box_signed)
    _box_along = _jit(_box_along)
    _segment_box = _jit(_segment_box)
    _box_clearance = _jit(_box_clearance)
    _capsules = _jit(_capsules)
    _box_capsule = _jit(_box_capsule)
    _wrap = _jit(_wrap)
    _angle3 = _jit(_angle3)
    _fused = _jit(_fused)
    _clearances_of = _jit(_clearances_of)
    _chair_clearances_of = _jit(_chair_clearances_of)


def _clearances(start, end, radius, pairs, cap, out) -> None:
    """:func:`_clearances_of` of every configuration, on threads (``batch.in_parts``)."""
    in_parts(lambda a, b, _: _clearances_of(start, end, radius, pairs, cap, out, a, b),
             len(start), least=_LEAST)


def _chair_clearances(start, end, radius, which, o2, R, centre, half, cap, steps, out
                      ) -> None:
    """:func:`_chair_clearances_of` of every configuration, on threads."""
    box = np.r_[centre, half]
    in_parts(lambda a, b, _: _chair_clearances_of(start, end, radius, which, o2, R, box, cap,
                                                  steps, out, a, b),
             len(start), least=_LEAST)


def clearances(hw: Hardware, J: Joints, cap: float = CLEARANCE_CAP
               ) -> tuple[np.ndarray, np.ndarray]:
    """(capsule-pair clearances (N, P), chair clearances (N, Pc)) [m], each at most cap
    (pairs farther apart than cap read cap). Empty where the design checks none."""
    start, end = capsules(hw, J)
    N = len(start)
    links = np.full((N, len(hw.pairs)), cap)
    if hw.bodies and len(hw.pairs):
        _clearances(start, end, hw.radius, hw.pairs, cap, links)
    chair = np.zeros((N, 0))
    if hw.box_half is not None:
        chair = np.empty((N, len(hw.chair_pairs)))
        _chair_clearances(start, end, hw.radius, hw.chair_pairs,
                          np.ascontiguousarray(J.o2), np.ascontiguousarray(J.R),
                          hw.box_centre, hw.box_half, cap, _GOLDEN_STEPS, chair)
    elif hw.chair_mesh is not None:
        from wscli.kinematics.chair_mesh import mesh_clearances

        chair = np.minimum(mesh_clearances(hw, start, end, J.o2, J.R), cap)
    return links, chair


def lowest_points(hw: Hardware, J: Joints) -> np.ndarray:
    """(N, 10) lowest z [m] of each moving body but the RRS lower links: the upper links,
    cylinders, pistons (legs 1-3 each) and the chair (+inf without one)."""
    start, end = capsules(hw, J)
    z = np.minimum(start[..., 2], end[..., 2])[:, 3:12] - hw.radius[None, 3:12]
    chair = np.full((len(z), 1), np.inf)
    if hw.has_chair:
        corners = _chair_points(hw)
        chair[:, 0] = (np.einsum("nj,kj->nk", J.R[:, 2, :], corners) + J.o2[:, 2:3]).min(axis=1)
    return np.concatenate([z, chair], axis=1)


def _chair_points(hw: Hardware) -> np.ndarray:
    """The points whose lowest is the chair's lowest: the box corners, or the mesh's convex
    hull vertices, in {n21}."""
    if hw.box_half is not None:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return hw.box_centre + signs * hw.box_half
    return np.asarray(hw.chair_mesh.convex_hull.vertices)


# -- margins ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Margins:
    """Every constraint's margin at N configurations (>= 0 holds), with the kind of each
    column: values (N, M) [rad for joint angles, m for clearances and the floor]; kind (M,)
    indices into :data:`KINDS`; labels (M,) what each column is."""

    values: np.ndarray
    kind: np.ndarray
    labels: list[str]

    def of_kind(self) -> dict[str, np.ndarray]:
        """(N,) least margin per kind the design checks."""
        starts = np.flatnonzero(np.r_[True, self.kind[1:] != self.kind[:-1]])
        if len(starts) != len(np.unique(self.kind)):  # a kind's columns apart: not in one run
            return {KINDS[k]: self.values[:, self.kind == k].min(axis=1)
                    for k in np.unique(self.kind)}
        # One run per kind (as the kernel lays them out): one pass, no copy of the columns
        # (0.13 s for 500,000 seeds, 0.31 s by masks).
        least = np.minimum.reduceat(self.values, starts, axis=1)
        return {KINDS[k]: least[:, i] for i, k in enumerate(self.kind[starts])}

    @property
    def least(self) -> np.ndarray:
        """(N,) the least margin of all."""
        if not self.values.shape[1]:
            return np.full(len(self.values), np.inf)
        return self.values.min(axis=1)

    def first_violated(self) -> np.ndarray:
        """(N,) index into :data:`KINDS` of the kind with the most negative margin, -1 where
        nothing is violated."""
        if not self.values.shape[1]:
            return np.full(len(self.values), -1)
        col = np.argmin(self.values, axis=1)
        return np.where(self.values[np.arange(len(col)), col] < 0, self.kind[col], -1)


def margins(hw: Hardware, J: Joints, kinds: list[str] | None = None,
            cap: float = CLEARANCE_CAP) -> Margins:
    """The margins of the kinds asked for (default: every kind the design checks)."""
    kinds = hw.kinds if kinds is None else kinds
    cols, kind, labels = [], [], []

    def add(name, values, what):
        cols.append(values)
        kind.extend([KINDS.index(name)] * values.shape[1])
        labels.extend(what)

    legs = [f"leg {j}" for j in (1, 2, 3)]
    if {"rrs_spherical", "spr_spherical", "elbow", "spr_revolute"} & set(kinds):
        ang = joint_angles(hw, J)
        if "rrs_spherical" in kinds:
            add("rrs_spherical", hw.rrs_spherical_max - ang["rrs_spherical"],
                [f"RRS spherical B_1{j}" for j in (1, 2, 3)])
        if "spr_spherical" in kinds:
            add("spr_spherical", hw.spr_spherical_max - ang["spr_spherical"],
                [f"SPR spherical A_2{j}" for j in (1, 2, 3)])
        if "elbow" in kinds:
            lo, hi = hw.elbow
            add("elbow", np.minimum(ang["elbow"] - lo, hi - ang["elbow"]),
                [f"elbow C_1{j}" for j in (1, 2, 3)])
        if "spr_revolute" in kinds:
            lo, hi = hw.spr_revolute
            a = ang["spr_revolute"]
            add("spr_revolute", np.minimum(a - lo, hi - a),
                [f"SPR revolute B_2{j}" for j in (1, 2, 3)])
    if {"interference", "chair"} & set(kinds):
        links, chair = clearances(hw, J, cap)
        if "interference" in kinds:
            add("interference", links - hw.min_clearance,
                [pair_name(a, b) for a, b in hw.pairs])
        if "chair" in kinds:
            add("chair", chair - hw.min_clearance,
                [f"chair/{BODIES[a // 3]}_{a % 3 + 1}" for a in hw.chair_pairs])
    if "floor" in kinds:
        low = lowest_points(hw, J)
        names = [f"{b} {leg}" for b in BODIES[1:] for leg in legs] + ["chair"]
        keep = np.r_[np.ones(9, bool), hw.has_chair]
        add("floor", low[:, keep] - hw.floor_z, [n for n, k in zip(names, keep, strict=True) if k])
    N = len(J.o2)
    values = np.concatenate(cols, axis=1) if cols else np.zeros((N, 0))
    return Margins(values, np.array(kind, dtype=int), labels)


def _layout(hw: Hardware, kinds: list[str]) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Columns of the margins of ``kinds`` in KINDS order: (kind index per column, labels,
    flags (7,) of the kinds present)."""
    kind, labels = [], []
    flags = np.zeros(len(KINDS), dtype=np.bool_)
    legs = (1, 2, 3)
    names = {"rrs_spherical": [f"RRS spherical B_1{j}" for j in legs],
             "spr_spherical": [f"SPR spherical A_2{j}" for j in legs],
             "elbow": [f"elbow C_1{j}" for j in legs],
             "spr_revolute": [f"SPR revolute B_2{j}" for j in legs],
             "interference": [pair_name(a, b) for a, b in hw.pairs],
             "chair": [f"chair/{BODIES[a // 3]}_{a % 3 + 1}" for a in hw.chair_pairs],
             "floor": [f"{b} leg {j}" for b in BODIES[1:] for j in legs]
             + (["chair"] if hw.has_chair else [])}
    for i, k in enumerate(KINDS):
        if k in kinds:
            flags[i] = True
            kind += [i] * len(names[k])
            labels += names[k]
    return np.array(kind, dtype=int), labels, flags


def fast_margins(hw: Hardware, m: Machine, q: np.ndarray, fk, kinds: list[str] | None = None,
                 cap: float = CLEARANCE_CAP) -> Margins:
    """:func:`margins` of actuator sets q (N, 6) with forward kinematics ``fk``, in one
    compiled pass (the same columns; a chair mesh through fcl)."""
    kinds = hw.kinds if kinds is None else kinds
    kind, labels, flags = _layout(hw, kinds)
    q = np.asarray(q, float)
    N = len(q)
    out = np.empty((N, len(kind)))
    if not len(kind) or not N:
        return Margins(out, kind, labels)
    f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    nan = np.nan
    lim = np.array([hw.rrs_spherical_max or nan, hw.spr_spherical_max or nan,
                    *(hw.elbow or (nan, nan)), *(hw.spr_revolute or (nan, nan)),
                    hw.min_clearance, nan if hw.floor_z is None else hw.floor_z])
    box = np.zeros(0) if hw.box_half is None else np.r_[hw.box_centre, hw.box_half]
    corners = _chair_points(hw) if hw.has_chair else np.zeros((0, 3))
    args = (f(q[:, :3]), f(fk.outer.o), f(fk.outer.R), f(fk.o2), f(fk.R),
            np.r_[m.E1, m.e1, m.E2, m.e2, m.d1], f(m.inner_base_rotation),
            f(m.inner_base_offset), f(RADIAL), f(AXES), f(hw.rrs_socket), f(hw.spr_socket),
            f(hw.revolute_home), lim, f(hw.radius), f(hw.cylinder_length),
            f(hw.piston_length), hw.pairs, hw.chair_pairs, box, f(corners), flags, cap,
            _GOLDEN_STEPS, out)
    in_parts(lambda a, b, _: _fused(*args, a, b), N, least=_LEAST)
    if flags[KINDS.index("chair")] and hw.chair_mesh is not None:
        from wscli.kinematics.chair_mesh import mesh_clearances

        start, end = capsules(hw, joints(m, q, fk))
        cols = kind == KINDS.index("chair")
        out[:, cols] = np.minimum(mesh_clearances(hw, start, end, fk.o2, fk.R), cap) \
            - hw.min_clearance
    return Margins(out, kind, labels)


# -- from a design ------------------------------------------------------------------------------


def solid_lengths(c, m: Machine) -> tuple[np.ndarray, np.ndarray]:
    """(cylinder, piston) lengths per leg [m]: as given, else a cylinder half the leg's
    shortest length and the shortest piston that stays in it at full stroke (r_max less the
    cylinder)."""
    cyl = 0.5 * m.r_limits[0] if c.cylinder_length is None else np.full(3, c.cylinder_length)
    pis = m.r_limits[1] - cyl if c.piston_length is None else np.full(3, c.piston_length)
    return np.asarray(cyl, float), np.asarray(pis, float)


def from_design(design, sim) -> Hardware | None:
    """The design's constraints (None for the ideal machine), the sockets from its home."""
    c = design.constraints
    if c is None:
        return None
    m = sim.machine
    rad = lambda v: None if v is None else float(np.deg2rad(v))  # noqa: E731
    rng = lambda v: None if v is None else tuple(np.deg2rad(v).tolist())  # noqa: E731
    lr = c.link_radius
    radius = np.repeat([0.0, 0.0, 0.0, 0.0, 0.0] if lr is None else
                       [lr.rrs_lower, lr.rrs_upper, lr.spr_cylinder, lr.spr_piston,
                        lr.spr_piston], 3)
    cyl, pis = solid_lengths(c, m)
    box_half = box_centre = mesh = None
    if c.chair is not None:
        if c.chair.size is not None:
            box_half = 0.5 * np.array(c.chair.size, float)
            box_centre = np.array(c.chair.offset, float)
        else:
            import trimesh

            mesh = trimesh.load(Path(c.chair.mesh), force="mesh")
            mesh.apply_translation(np.array(c.chair.offset, float))
    home = sim.home
    J = joints(m, m.home[None], home)
    up = _upper_direction(J)[0]
    leg = _in_frame(J.Rb, _leg_direction(J))[0]
    hw = Hardware(rad(c.rrs_spherical_max_deg), rad(c.spr_spherical_max_deg), rng(c.elbow_deg),
                  rng(c.spr_revolute_deg), np.ascontiguousarray(radius), np.asarray(cyl, float),
                  np.asarray(pis, float), c.checks_bodies, box_half, box_centre, mesh,
                  float(c.min_clearance), c.floor_z, up, leg, _revolute(J)[0],
                  _pairs(m.shared_joints, bool(radius[9] <= radius[6])),
                  np.arange(9, dtype=np.int64))  # the chair: every body but the pistons
    return hw


def pose_report(hw: Hardware, m: Machine, q: np.ndarray, o1: np.ndarray, R1: np.ndarray,
                o2: np.ndarray, R: np.ndarray) -> dict:
    """One configuration against the constraints, for ``wscli fk`` and ``wscli ik``: ok, the
    constraints violated (by name), the least clearance between bodies [m] (None without
    bodies) and every joint angle [deg] (RRS and SPR spherical from their sockets, RRS elbow,
    SPR revolute from home)."""
    from wscli.kinematics.simulator import Poses, TerminalPoses

    one = lambda a: np.asarray(a, float)[None]  # noqa: E731
    pose = Poses(one(o1), one(R1), np.ones(1, bool), np.zeros(1))
    fk = TerminalPoses(one(o2), one(R), pose, pose, np.ones(1, bool), one(q))
    J = joints(m, one(q), fk)
    mg = margins(hw, J)
    values = mg.values[0]
    violated = [label for label, v in zip(mg.labels, values, strict=True) if v < 0]
    bodies = np.isin(mg.kind, [KINDS.index("interference"), KINDS.index("chair")])
    least = float(values[bodies].min() + hw.min_clearance) if bodies.any() else None
    angles = joint_angles(hw, J)
    return {"ok": not violated, "violated": violated, "min_clearance_m": least,
            "joint_angles_deg": {k: np.rad2deg(v[0]).tolist() for k, v in angles.items()}}
