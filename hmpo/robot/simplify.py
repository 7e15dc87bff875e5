"""Deterministic low-poly meshes: vertex clustering with quadric-optimal representatives.

Lindstrom's out-of-core simplification: vertices are snapped to a regular grid, every cell
becomes one vertex placed where the summed face-plane quadrics of its faces are smallest
(which keeps flat faces flat and edges sharp, unlike the cell mean), and faces whose corners
land in fewer than three cells vanish. Everything is integer grid arithmetic plus numpy
reductions in a fixed order, so the same input gives the same bytes on every machine; UV seams
of the textured meshes merge for free because positions alone decide the cells.
"""

from __future__ import annotations

import numpy as np


def _face_quadrics(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Area-weighted plane quadrics (F, 4, 4) of triangles."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    area = 0.5 * norm
    n = n / np.maximum(norm, 1e-300)[:, None]
    plane = np.concatenate([n, -np.einsum("ij,ij->i", n, a)[:, None]], axis=1)
    return area[:, None, None] * plane[:, :, None] * plane[:, None, :]


def _canonical_faces(f: np.ndarray) -> np.ndarray:
    """Drop degenerate and duplicate triangles, keeping winding and first-seen order."""
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    if len(f) == 0:
        return f.reshape(0, 3)
    # Rotate each triangle so its smallest index is first: same winding, one spelling.
    k = np.argmin(f, axis=1)
    rows = np.arange(len(f))[:, None]
    rot = f[rows, (k[:, None] + np.arange(3)[None, :]) % 3]
    _, first = np.unique(rot, axis=0, return_index=True)
    return rot[np.sort(first)]


def cluster_simplify(
    vertices: np.ndarray, faces: np.ndarray, cell: float
) -> tuple[np.ndarray, np.ndarray]:
    """Simplify a triangle mesh on a grid of ``cell`` metres; returns (vertices, faces)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    lo = v.min(axis=0)
    cells = np.floor((v - lo) / cell).astype(np.int64)
    dims = cells.max(axis=0) + 1
    key = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    _, vert_cluster = np.unique(key, return_inverse=True)
    vert_cluster = vert_cluster.reshape(-1)
    n_clusters = int(vert_cluster.max()) + 1

    # Sum quadrics per cluster: each face contributes to the clusters of its three corners.
    Qf = np.tile(_face_quadrics(v, f).reshape(len(f), 16), (3, 1))
    idx = vert_cluster[f.T.reshape(-1)]  # corner-major, matching the tiled quadrics
    Q = np.stack(
        [np.bincount(idx, weights=Qf[:, k], minlength=n_clusters) for k in range(16)], axis=1
    ).reshape(n_clusters, 4, 4)
    counts = np.bincount(vert_cluster, minlength=n_clusters).astype(np.float64)
    mean = (
        np.stack(
            [np.bincount(vert_cluster, weights=v[:, d], minlength=n_clusters) for d in range(3)], 1
        )
        / counts[:, None]
    )

    # Minimise x'Ax + 2b'x + w|x - mean|^2: the small pull towards the mean decides the
    # directions the quadric leaves free (flat patches, straight edges) and keeps the solve
    # well conditioned.
    A = Q[:, :3, :3]
    b = Q[:, :3, 3]
    w = 1e-3 * np.trace(A, axis1=1, axis2=2) / 3 + 1e-12
    M = A + w[:, None, None] * np.eye(3)
    rhs = -b + w[:, None] * mean
    x = np.linalg.solve(M, rhs[:, :, None])[:, :, 0]
    # A representative far outside its cell means an ill-posed quadric: fall back to the mean.
    far = np.linalg.norm(x - mean, axis=1) > cell
    x[far] = mean[far]

    new_faces = _canonical_faces(vert_cluster[f])
    used = np.unique(new_faces)
    remap = np.full(n_clusters, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return x[used], remap[new_faces]


def simplify_to_budget(
    vertices: np.ndarray,
    faces: np.ndarray,
    max_faces: int,
    iterations: int = 14,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Finest grid whose result has at most ``max_faces`` triangles (bisection on log cell).

    Returns (vertices, faces, cell). Meshes already within budget come back unchanged with
    cell 0.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) <= max_faces:
        return v, f, 0.0
    extent = float(np.max(v.max(axis=0) - v.min(axis=0)))
    lo, hi = np.log(extent * 1e-4), np.log(extent)  # lo: too fine (over budget), hi: coarse
    best = cluster_simplify(v, f, float(np.exp(hi)))
    best_cell = float(np.exp(hi))
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        cell = float(np.exp(mid))
        cand = cluster_simplify(v, f, cell)
        if len(cand[1]) <= max_faces:
            hi, best, best_cell = mid, cand, cell
        else:
            lo = mid
    return best[0], best[1], best_cell
