"""Exact distance and penetration queries between oriented boxes and segments (numba kernels).

Two queries serve every cost term and the dense checks:

* :func:`box_box_overlap` -- separating-axis test over the 15 candidate axes of two oriented
  boxes. Positive: penetration depth (the minimum overlap over the axes). Negative: the largest
  gap along any axis, a lower bound of the true distance (what the dense certificate needs).
* :func:`segment_box_distance` -- signed distance between a segment and an oriented box, exact:
  positive outside (Euclidean distance), negative inside (minus the depth of the deepest
  segment point). Capsules are segments plus a radius.

Both also return the gradient of their value with respect to a rigid motion of the (first) box:
``g_t`` for a translation of its centre and ``g_r`` for a small rotation ``w`` about its centre
(``R <- (I + [w]x) R``), so callers map them to joints with the link Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

_EPS = 1e-12


@njit(cache=True)
def bounding_radii(half):
    """(N,) radius of each box's bounding sphere: the length of its half-extents ``half`` (N, 3)."""
    radii = np.empty(half.shape[0])
    for i in range(half.shape[0]):
        radii[i] = np.sqrt(half[i, 0] ** 2 + half[i, 1] ** 2 + half[i, 2] ** 2)
    return radii


@njit(cache=True, fastmath=False)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, inline="always")
def _axis_overlap(kx, ky, kz, R1, h1, R2, h2, tx, ty, tz):
    r1 = 0.0
    r2 = 0.0
    for m in range(3):
        r1 += h1[m] * abs(R1[0, m] * kx + R1[1, m] * ky + R1[2, m] * kz)
        r2 += h2[m] * abs(R2[0, m] * kx + R2[1, m] * ky + R2[2, m] * kz)
    return r1 + r2 - abs(tx * kx + ty * ky + tz * kz)


@njit(cache=True)
def box_box_overlap(c1, R1, h1, c2, R2, h2, g_t, g_r, enough=np.inf):
    """Signed SAT overlap of box 1 (c1, R1 columns = axes, h1 half extents) and box 2.

    Returns the penetration depth (> 0) or minus the largest axis gap (<= 0). When > 0, ``g_t``
    and ``g_r`` (3,) receive the gradient of the depth w.r.t. box 1's translation and rotation
    (the gradient of the active axis' overlap, exact almost everywhere); otherwise zeros.
    The first axis gap larger than ``enough`` is returned at once (as minus that gap): 0 for
    callers that only ask whether the boxes overlap, a running minimum for those that want
    the smallest gap of many pairs (the largest gap is never below one axis' gap).
    """
    tx = c2[0] - c1[0]
    ty = c2[1] - c1[1]
    tz = c2[2] - c1[2]
    best = np.inf
    best_kind = -1
    best_i = 0
    best_j = 0
    best_norm = 1.0
    gap = -np.inf
    for d in range(3):
        g_t[d] = 0.0
        g_r[d] = 0.0
    for kind in range(3):
        for i in range(3):
            for j in range(3 if kind == 2 else 1):
                if kind == 0:
                    kx, ky, kz = R1[0, i], R1[1, i], R1[2, i]
                    norm = 1.0
                elif kind == 1:
                    kx, ky, kz = R2[0, i], R2[1, i], R2[2, i]
                    norm = 1.0
                else:
                    ux = R1[1, i] * R2[2, j] - R1[2, i] * R2[1, j]
                    uy = R1[2, i] * R2[0, j] - R1[0, i] * R2[2, j]
                    uz = R1[0, i] * R2[1, j] - R1[1, i] * R2[0, j]
                    norm = np.sqrt(ux * ux + uy * uy + uz * uz)
                    # Near-parallel edges: the face axes already cover this direction.
                    if norm < 1e-6:
                        continue
                    kx, ky, kz = ux / norm, uy / norm, uz / norm
                ov = _axis_overlap(kx, ky, kz, R1, h1, R2, h2, tx, ty, tz)
                if -ov > gap:
                    gap = -ov
                    if gap > enough:
                        return ov
                if ov < best:
                    best = ov
                    best_kind = kind
                    best_i = i
                    best_j = j
                    best_norm = norm
    if best <= 0.0:
        return -gap
    t = np.empty(3)
    t[0] = tx
    t[1] = ty
    t[2] = tz
    k = np.empty(3)
    u = np.empty(3)
    # Gradient of the active axis' overlap.
    if best_kind == 0:
        for d in range(3):
            k[d] = R1[d, best_i]
    elif best_kind == 1:
        for d in range(3):
            k[d] = R2[d, best_i]
    else:
        _cross(R1[:, best_i], R2[:, best_j], u)
        for d in range(3):
            k[d] = u[d] / best_norm
    tk = t[0] * k[0] + t[1] * k[1] + t[2] * k[2]
    st = 1.0 if tk >= 0.0 else -1.0
    for d in range(3):
        g_t[d] = st * k[d]
    s1 = np.empty(3)
    s2 = np.empty(3)
    for m in range(3):
        p1 = R1[0, m] * k[0] + R1[1, m] * k[1] + R1[2, m] * k[2]
        p2 = R2[0, m] * k[0] + R2[1, m] * k[1] + R2[2, m] * k[2]
        s1[m] = 1.0 if p1 >= 0.0 else -1.0
        s2[m] = 1.0 if p2 >= 0.0 else -1.0
    tmp = np.empty(3)
    if best_kind == 0:
        # k is box 1's own face normal: it turns with the box.
        v = np.empty(3)
        for d in range(3):
            v[d] = -st * t[d]
            for m in range(3):
                v[d] += h2[m] * s2[m] * R2[d, m]
        _cross(k, v, g_r)
        return best
    # Box 1's extents along a direction it does not own.
    for m in range(3):
        _cross(R1[:, m], k, tmp)
        for d in range(3):
            g_r[d] += h1[m] * s1[m] * tmp[d]
    if best_kind == 2:
        # The axis a_i x b_j turns with box 1 too: add dOverlap/dk projected, through du.
        G = np.empty(3)
        for d in range(3):
            G[d] = -st * t[d]
            for m in range(3):
                G[d] += h1[m] * s1[m] * R1[d, m] + h2[m] * s2[m] * R2[d, m]
        gk = G[0] * k[0] + G[1] * k[1] + G[2] * k[2]
        gp = np.empty(3)
        for d in range(3):
            gp[d] = (G[d] - gk * k[d]) / best_norm
        # w . (a_i x (b_j x g'))
        bxg = np.empty(3)
        _cross(R2[:, best_j], gp, bxg)
        _cross(R1[:, best_i], bxg, tmp)
        for d in range(3):
            g_r[d] += tmp[d]
    return best


@njit(cache=True)
def overlap_matrix(centers, rotations, half, other_c, other_R, other_h):
    """(S, B, O) whether box b of sample s (``centers`` (S, B, 3), ``rotations`` (S, B, 3, 3),
    ``half`` (B, 3)) overlaps box o of a fixed set (``other_*``): :func:`box_box_overlap` > 0,
    for every pair at once."""
    n_samples, n_boxes, n_other = centers.shape[0], centers.shape[1], other_c.shape[0]
    out = np.zeros((n_samples, n_boxes, n_other), dtype=np.bool_)
    g_t = np.zeros(3)
    g_r = np.zeros(3)
    for s in range(n_samples):
        for b in range(n_boxes):
            for o in range(n_other):
                v = box_box_overlap(
                    centers[s, b],
                    rotations[s, b],
                    half[b],
                    other_c[o],
                    other_R[o],
                    other_h[o],
                    g_t,
                    g_r,
                    0.0,
                )
                out[s, b, o] = v > 0.0
    return out


@njit(cache=True)
def _quad_min(a, b, c, lo, hi):
    # Minimum of a s^2 + b s + c on [lo, hi] (a >= 0).
    if a > _EPS:
        s = -b / (2.0 * a)
        if s < lo:
            s = lo
        elif s > hi:
            s = hi
    else:
        s = lo if (b * lo) <= (b * hi) else hi
    return a * s * s + b * s + c, s


WORK_SIZE = 48


@njit(cache=True)
def segment_box_distance(p0, p1, c, R, h, x_out, n_out, work):
    """Exact signed distance from segment p0-p1 to the box (c, R, h); returns (sd, s).

    ``s`` in [0, 1] locates the closest (outside) or deepest (inside) segment point, written to
    ``x_out`` in world coordinates; ``n_out`` gets the world gradient of ``sd`` w.r.t. that
    point (the box's outward unit normal there; inside, where the deepest point sits on two
    faces' bisector, the convex combination of both normals). The gradient of ``sd`` w.r.t.
    the box's translation is ``-n`` and w.r.t. its rotation ``-(x - c) x n``. ``work`` is a
    scratch array of at least ``WORK_SIZE`` floats (kernels reuse one: no allocation here).
    """
    # work layout: q0 0:3, dq 3:6, breakpoints 6:14, lines a 14:20 / b 20:26, candidates 26:43,
    # local normal 43:46.
    for i in range(3):
        a = 0.0
        b = 0.0
        for d in range(3):
            a += R[d, i] * (p0[d] - c[d])
            b += R[d, i] * (p1[d] - p0[d])
        work[i] = a
        work[3 + i] = b
        work[43 + i] = 0.0
    # Outside distance^2 is convex and piecewise quadratic in s, with breakpoints where a
    # coordinate crosses a face plane: minimise each piece in closed form.
    work[6] = 0.0
    work[7] = 1.0
    nb = 2
    for i in range(3):
        if abs(work[3 + i]) > _EPS:
            for sgn in (-1.0, 1.0):
                s = (sgn * h[i] - work[i]) / work[3 + i]
                if 0.0 < s < 1.0:
                    # insertion into the sorted list work[6:6+nb]
                    pos = 6 + nb
                    while pos > 6 and work[pos - 1] > s:
                        work[pos] = work[pos - 1]
                        pos -= 1
                    work[pos] = s
                    nb += 1
    best_f = np.inf
    best_s = 0.0
    for piece in range(nb - 1):
        lo = work[6 + piece]
        hi = work[7 + piece]
        mid = 0.5 * (lo + hi)
        qa = 0.0
        qb = 0.0
        qc = 0.0
        for i in range(3):
            pm = work[i] + mid * work[3 + i]
            if pm > h[i]:
                e = h[i]
            elif pm < -h[i]:
                e = -h[i]
            else:
                continue
            r0 = work[i] - e
            di = work[3 + i]
            qa += di * di
            qb += 2.0 * di * r0
            qc += r0 * r0
        f, s = _quad_min(qa, qb, qc, lo, hi)
        if f < best_f:
            best_f = f
            best_s = s
    if best_f > 1e-18:
        dist = 0.0
        for i in range(3):
            p = work[i] + best_s * work[3 + i]
            cl = min(max(p, -h[i]), h[i])
            work[43 + i] = p - cl
            dist += (p - cl) * (p - cl)
        dist = np.sqrt(dist)
        for i in range(3):
            work[43 + i] /= dist
        sd = dist
    else:
        # The segment meets the box: depth is max_i(|p_i| - h_i), the max of six lines in s,
        # convex, so its minimum is at an end or where two lines cross.
        for i in range(3):
            work[14 + 2 * i] = work[i] - h[i]
            work[20 + 2 * i] = work[3 + i]
            work[14 + 2 * i + 1] = -work[i] - h[i]
            work[20 + 2 * i + 1] = -work[3 + i]
        work[26] = 0.0
        work[27] = 1.0
        ncand = 2
        for a in range(6):
            for b in range(a + 1, 6):
                db = work[20 + a] - work[20 + b]
                if abs(db) > _EPS:
                    s = (work[14 + b] - work[14 + a]) / db
                    if 0.0 < s < 1.0:
                        work[26 + ncand] = s
                        ncand += 1
        sd = np.inf
        for ci in range(ncand):
            s = work[26 + ci]
            g = -np.inf
            for a in range(6):
                v = work[14 + a] + work[20 + a] * s
                if v > g:
                    g = v
            if g < sd:
                sd = g
                best_s = s
        # At a crossing of an ascending and a descending line the minimum moves with both:
        # its gradient is their convex combination (the LP dual weights), else one line's.
        la = -1
        lb = -1
        for a in range(6):
            if work[14 + a] + work[20 + a] * best_s >= sd - 1e-12:
                if la < 0 or work[20 + a] > work[20 + la]:
                    la = a
                if lb < 0 or work[20 + a] < work[20 + lb]:
                    lb = a
        lam = 1.0
        if work[20 + la] > 0.0 > work[20 + lb] and la != lb and 0.0 < best_s < 1.0:
            lam = -work[20 + lb] / (work[20 + la] - work[20 + lb])
        elif best_s <= 0.0:
            la = lb
        work[43 + la // 2] += lam * (1.0 if la % 2 == 0 else -1.0)
        if lam < 1.0:
            work[43 + lb // 2] += (1.0 - lam) * (1.0 if lb % 2 == 0 else -1.0)
    for d in range(3):
        x_out[d] = p0[d] + best_s * (p1[d] - p0[d])
        n_out[d] = R[d, 0] * work[43] + R[d, 1] * work[44] + R[d, 2] * work[45]
    return sd, best_s


@njit(cache=True)
def point_segment_distance(p, a, b):
    """Euclidean distance from point p to segment a-b."""
    ab0 = b[0] - a[0]
    ab1 = b[1] - a[1]
    ab2 = b[2] - a[2]
    den = ab0 * ab0 + ab1 * ab1 + ab2 * ab2
    s = 0.0
    if den > _EPS:
        s = ((p[0] - a[0]) * ab0 + (p[1] - a[1]) * ab1 + (p[2] - a[2]) * ab2) / den
        s = min(max(s, 0.0), 1.0)
    d0 = a[0] + s * ab0 - p[0]
    d1 = a[1] + s * ab1 - p[1]
    d2 = a[2] + s * ab2 - p[2]
    return np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@njit(cache=True)
def segment_near_box(p0, p1, c, R, h, pad):
    """Whether segment p0-p1 meets the box grown by ``pad`` on every side (slab test).

    False proves the distance exceeds ``pad`` (the grown box contains every point within
    ``pad`` of the box), so callers skip the exact query; True decides nothing.
    """
    t0 = 0.0
    t1 = 1.0
    for i in range(3):
        a = R[0, i] * (p0[0] - c[0]) + R[1, i] * (p0[1] - c[1]) + R[2, i] * (p0[2] - c[2])
        d = R[0, i] * (p1[0] - p0[0]) + R[1, i] * (p1[1] - p0[1]) + R[2, i] * (p1[2] - p0[2])
        e = h[i] + pad
        if abs(d) < _EPS:
            if abs(a) > e:
                return False
            continue
        ta = (-e - a) / d
        tb = (e - a) / d
        if ta > tb:
            ta, tb = tb, ta
        if ta > t0:
            t0 = ta
        if tb < t1:
            t1 = tb
        if t0 > t1:
            return False
    return True


@njit(cache=True)
def point_box_distance(p, c, R, h):
    """Euclidean distance from point p to the box (c, R, h); 0 inside."""
    d2 = 0.0
    for i in range(3):
        v = R[0, i] * (p[0] - c[0]) + R[1, i] * (p[1] - c[1]) + R[2, i] * (p[2] - c[2])
        e = abs(v) - h[i]
        if e > 0.0:
            d2 += e * e
    return np.sqrt(d2)


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` radians about ``axis`` (Rodrigues)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def box_box(
    c1: np.ndarray, R1: np.ndarray, h1: np.ndarray, c2: np.ndarray, R2: np.ndarray, h2: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """Python entry to :func:`box_box_overlap`: (signed overlap, g_t, g_r)."""
    g_t = np.zeros(3)
    g_r = np.zeros(3)
    args = [np.ascontiguousarray(a, dtype=np.float64) for a in (c1, R1, h1, c2, R2, h2)]
    v = box_box_overlap(*args, g_t, g_r)
    return float(v), g_t, g_r


def segment_box(
    p0: np.ndarray, p1: np.ndarray, c: np.ndarray, R: np.ndarray, h: np.ndarray
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Python entry to :func:`segment_box_distance`: (signed distance, s, point, normal)."""
    x = np.zeros(3)
    n = np.zeros(3)
    args = [np.ascontiguousarray(a, dtype=np.float64) for a in (p0, p1, c, R, h)]
    sd, s = segment_box_distance(*args, x, n, np.empty(WORK_SIZE))
    return float(sd), float(s), x, n


@dataclass
class Boxes:
    """A set of oriented boxes: centres (N, 3), rotations (N, 3, 3) (columns = axes), half
    extents (N, 3)."""

    centers: np.ndarray
    rotations: np.ndarray
    half_extents: np.ndarray

    def __len__(self) -> int:
        return len(self.centers)

    def inflated(self, margin: float) -> Boxes:
        """Boxes grown by ``margin`` on every side (they contain the margin's Minkowski sum)."""
        return Boxes(self.centers, self.rotations, self.half_extents + margin)

    def concat(self, other: Boxes) -> Boxes:
        return Boxes(
            np.concatenate([self.centers, other.centers]),
            np.concatenate([self.rotations, other.rotations]),
            np.concatenate([self.half_extents, other.half_extents]),
        )

    def corners(self) -> np.ndarray:
        """The 8 corners of each box, (N, 8, 3)."""
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        local = signs[None] * self.half_extents[:, None]
        return self.centers[:, None] + np.einsum("nij,nkj->nki", self.rotations, local)

    @staticmethod
    def empty() -> Boxes:
        return Boxes(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)))
