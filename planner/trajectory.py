"""Waypoint trajectories (the paper's matrix Q) with cubic Hermite interpolation.

A :class:`Trajectory` holds waypoints ``q_i``, velocities ``q'_i`` and times ``t_i``; between two
waypoints the configuration is the cubic Hermite polynomial through both positions and
velocities, so ``q(t)`` is C1 everywhere. The optimiser chooses the positions only: the
velocities follow from them through a clamped cubic spline (:class:`SplineBasis`), which
makes ``q(t)`` C2 as the paper assumes and keeps every sampled quantity *linear* in the
waypoints, so gradients pass through constant matrices.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


def hermite_basis(tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """Cubic Hermite basis h00, h10, h01, h11 at tau in [0, 1]."""
    t2 = tau * tau
    t3 = t2 * tau
    return 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + tau, -2 * t3 + 3 * t2, t3 - t2


def hermite_basis_d(tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """d/dtau of :func:`hermite_basis`."""
    t2 = tau * tau
    return 6 * t2 - 6 * tau, 3 * t2 - 4 * tau + 1, -6 * t2 + 6 * tau, 3 * t2 - 2 * tau


@dataclass
class Trajectory:
    """Waypoints (n+1, M), velocities (n+1, M) and strictly increasing times (n+1,).

    Outside ``[times[0], times[-1]]`` the robot holds the end configuration at rest.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    @property
    def t_start(self) -> float:
        return float(self.times[0])

    @property
    def t_end(self) -> float:
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start

    def at(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (..., M) at times ``t`` (...)."""
        t = np.asarray(t, dtype=np.float64)
        tt = np.clip(t, self.times[0], self.times[-1])
        i = np.clip(np.searchsorted(self.times, tt, side="right") - 1, 0, len(self.times) - 2)
        h = self.times[i + 1] - self.times[i]
        tau = ((tt - self.times[i]) / h)[..., None]
        hh = h[..., None]
        p0, p1 = self.positions[i], self.positions[i + 1]
        v0, v1 = self.velocities[i] * hh, self.velocities[i + 1] * hh
        b = hermite_basis(tau)
        db = hermite_basis_d(tau)
        q = b[0] * p0 + b[1] * v0 + b[2] * p1 + b[3] * v1
        qd = (db[0] * p0 + db[1] * v0 + db[2] * p1 + db[3] * v1) / hh
        outside = ((t < self.times[0]) | (t > self.times[-1]))[..., None]
        return q, np.where(outside, 0.0, qd)

    def until(self, t: float) -> Trajectory:
        """The part before ``t``, ending with a waypoint at ``t`` (exact: a cubic piece is
        fixed by its end values and slopes)."""
        keep = self.times < t - 1e-9
        q, qd = self.at(np.array([t]))
        return Trajectory(
            np.append(self.times[keep], t),
            np.vstack([self.positions[keep], q]),
            np.vstack([self.velocities[keep], qd]),
        )

    def then(self, other: Trajectory) -> Trajectory:
        """This trajectory followed by ``other``, which must start where this one ends."""
        if abs(other.t_start - self.t_end) > 1e-9:
            raise ValueError("trajectories do not meet in time")
        return Trajectory(
            np.concatenate([self.times, other.times[1:]]),
            np.vstack([self.positions, other.positions[1:]]),
            np.vstack([self.velocities[:-1], other.velocities]),
        )

    def dense(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times, positions and velocities every <= ``dt`` seconds, waypoints included."""
        pieces = [self.times[:1]]
        for a, b in zip(self.times[:-1], self.times[1:], strict=True):
            k = max(1, int(np.ceil((b - a) / dt - 1e-9)))
            pieces.append(a + (b - a) * np.arange(1, k + 1) / k)
        t = np.concatenate(pieces)
        q, qd = self.at(t)
        return t, q, qd

    def _segment_cubics(self) -> tuple[np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """Per segment (n, M): its duration h, the Hermite terms (p0, h v0, p1, h v1) and the
        coefficients (a, b, c) of its velocity, h q'(tau) = a tau^2 + b tau + c, tau in [0, 1]."""
        h = np.diff(self.times)[:, None]
        p0, p1 = self.positions[:-1], self.positions[1:]
        v0, v1 = self.velocities[:-1] * h, self.velocities[1:] * h
        a = 6 * p0 + 3 * v0 - 6 * p1 + 3 * v1
        b = -6 * p0 - 4 * v0 + 6 * p1 - 2 * v1
        return h, (p0, v0, p1, v1), (a, b, v0)

    def segment_speed_bounds(self) -> np.ndarray:
        """Exact max |q'_m(t)| on each segment (n, M): velocity is quadratic in tau there."""
        h, _, (a, b, c) = self._segment_cubics()
        best = np.maximum(np.abs(c), np.abs(a + b + c))
        with np.errstate(divide="ignore", invalid="ignore"):
            tv = np.where(np.abs(a) > 1e-12, -b / (2 * a), -1.0)
        inside = (tv > 0) & (tv < 1)
        vv = np.abs(a * tv * tv + b * tv + c)
        best = np.where(inside, np.maximum(best, vv), best)
        return best / h

    def segment_position_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact min and max of q_m(t) on each segment, (n, M) each: the cubic's extrema are at
        the segment ends or where its (quadratic) velocity vanishes."""
        _, (p0, v0, p1, v1), (a, b, c) = self._segment_cubics()
        lo, hi = np.minimum(p0, p1), np.maximum(p0, p1)
        disc = b * b - 4 * a * c
        with np.errstate(divide="ignore", invalid="ignore"):
            sq = np.sqrt(np.maximum(disc, 0.0))
            roots = [
                np.where(np.abs(a) > 1e-12, (-b + sq) / (2 * a), -c / np.where(b == 0, 1, b)),
                np.where(np.abs(a) > 1e-12, (-b - sq) / (2 * a), -1.0),
            ]
        for tau in roots:
            ok = (disc >= 0) & (tau > 0) & (tau < 1)
            tau = np.where(ok, tau, 0.0)
            b0, b1, b2, b3 = hermite_basis(tau)
            q = b0 * p0 + b1 * v0 + b2 * p1 + b3 * v1
            lo = np.where(ok, np.minimum(lo, q), lo)
            hi = np.where(ok, np.maximum(hi, q), hi)
        return lo, hi

    def limit_violation(
        self, lower: np.ndarray, upper: np.ndarray, vmax: np.ndarray
    ) -> tuple[float, float]:
        """Largest position (rad) and velocity (rad/s) limit excess over the whole trajectory,
        exact (per-segment extrema of the cubic and of its velocity); <= 0: within limits."""
        lo, hi = self.segment_position_bounds()
        pos = float(np.max(np.maximum(hi - upper, lower - lo)))
        vel = float(np.max(self.segment_speed_bounds() - vmax))
        return pos, vel

    def path_length(self, dt: float = 0.01) -> float:
        """Joint-space path length (rad, Euclidean norm of the 7-vector) on samples every dt."""
        _, q, _ = self.dense(dt)
        return float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())


def straight_line(q_start: np.ndarray, q_goal: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Waypoint positions (n+1, M) on the joint-space line, spaced by a smooth time law.

    The smoothstep spacing starts and ends at rest, so the spline velocities stay small.
    """
    s = (times - times[0]) / (times[-1] - times[0])
    s = 3 * s**2 - 2 * s**3
    return q_start[None] + s[:, None] * (q_goal - q_start)[None]


@dataclass(frozen=True)
class SplineBasis:
    """Linear maps from waypoint positions to sampled positions/velocities (uniform knots).

    With ``P`` (n+1, M) the positions and ``v0``/``vn`` the fixed end velocities:
    ``q(samples) = A @ P + a0 v0 + an vn`` and ``q'(samples) = Ad @ P + ad0 v0 + adn vn``.
    ``G``/``g0``/``gn`` give velocities at 3 Gauss points per segment with weights ``gw``
    (so the smoothness integral of the quadratic-velocity pieces is exact).
    """

    n: int
    h: float
    k: int
    A: np.ndarray
    a0: np.ndarray
    an: np.ndarray
    Ad: np.ndarray
    ad0: np.ndarray
    adn: np.ndarray
    G: np.ndarray
    g0: np.ndarray
    gn: np.ndarray
    gw: np.ndarray
    sample_tau: np.ndarray  # (S,) sample times relative to the start
    sample_w: np.ndarray  # (S,) trapezoid weights summing to 1: (1/T) integral

    @property
    def duration(self) -> float:
        return self.n * self.h

    def velocity_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _velocity_map(self.n, self.h)

    def velocities(self, P: np.ndarray, v0: np.ndarray, vn: np.ndarray) -> np.ndarray:
        """Spline velocities (n+1, M) at the waypoints."""
        K, k0, kn = self.velocity_map()
        return K @ P + k0[:, None] * v0[None] + kn[:, None] * vn[None]


@lru_cache(maxsize=64)
def _velocity_map(n: int, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # Clamped spline: v_{i-1} + 4 v_i + v_{i+1} = 3 (q_{i+1} - q_{i-1}) / h, v_0, v_n given.
    K = np.zeros((n + 1, n + 1))
    k0 = np.zeros(n + 1)
    kn = np.zeros(n + 1)
    k0[0] = 1.0
    kn[n] = 1.0
    if n >= 2:
        T = 4 * np.eye(n - 1) + np.eye(n - 1, k=1) + np.eye(n - 1, k=-1)
        rhs = np.zeros((n - 1, n + 1))
        for r in range(n - 1):
            rhs[r, r + 2] += 3 / h
            rhs[r, r] -= 3 / h
        b0 = np.zeros(n - 1)
        bn = np.zeros(n - 1)
        b0[0] = -1.0
        bn[-1] = -1.0
        Tinv = np.linalg.inv(T)
        K[1:n] = Tinv @ rhs
        k0[1:n] = Tinv @ b0
        kn[1:n] = Tinv @ bn
    for arr in (K, k0, kn):
        arr.flags.writeable = False
    return K, k0, kn


def _sample_rows(n: int, h: float, seg: np.ndarray, tau: np.ndarray, deriv: bool):
    Bq = np.zeros((len(seg), n + 1))
    Bv = np.zeros((len(seg), n + 1))
    b = hermite_basis_d(tau) if deriv else hermite_basis(tau)
    rows = np.arange(len(seg))
    scale = 1.0 / h if deriv else 1.0
    Bq[rows, seg] += b[0] * scale
    Bq[rows, seg + 1] += b[2] * scale
    Bv[rows, seg] += b[1] * h * scale
    Bv[rows, seg + 1] += b[3] * h * scale
    return Bq, Bv


@lru_cache(maxsize=64)
def spline_basis(n: int, h: float, k: int) -> SplineBasis:
    """The maps for ``n`` segments of ``h`` seconds sampled ``k`` times per segment."""
    K, k0, kn = _velocity_map(n, h)
    seg = np.append(np.repeat(np.arange(n), k), n - 1)
    tau = np.append(np.tile(np.arange(k) / k, n), 1.0)

    def compose(deriv: bool, seg=seg, tau=tau):
        Bq, Bv = _sample_rows(n, h, seg, tau, deriv)
        return Bq + Bv @ K, Bv @ k0, Bv @ kn

    A, a0, an = compose(False)
    Ad, ad0, adn = compose(True)
    gl = np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)]) * 0.5 + 0.5
    glw = np.array([5.0, 8.0, 5.0]) / 18.0
    gseg = np.repeat(np.arange(n), 3)
    gtau = np.tile(gl, n)
    G, g0, gn = compose(True, gseg, gtau)
    gw = np.tile(glw, n) * h
    st = (seg + tau) * h
    sw = np.full(len(st), 1.0 / (n * k))
    sw[0] *= 0.5
    sw[-1] *= 0.5
    out = SplineBasis(n, h, k, A, a0, an, Ad, ad0, adn, G, g0, gn, gw, st, sw)
    for arr in (A, a0, an, Ad, ad0, adn, G, g0, gn, gw, st, sw):
        arr.flags.writeable = False
    return out
