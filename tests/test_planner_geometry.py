"""Exact box-box penetration and segment-box distance: known values, brute force, gradients."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.planner.geometry import Boxes, box_box, overlap_matrix, rotation_about, segment_box

I3 = np.eye(3)
H = np.array([0.1, 0.1, 0.1])


def _expm(w: np.ndarray) -> np.ndarray:
    a = np.linalg.norm(w)
    return rotation_about(w, a) if a > 0 else np.eye(3)


def _random_box(rng, spread=0.1):
    return rng.normal(size=3) * spread, _expm(rng.normal(size=3)), rng.uniform(0.03, 0.2, 3)


def test_axis_aligned_overlap_of_3cm_is_003():
    depth, g_t, _ = box_box([0, 0, 0], I3, H, [0.17, 0, 0], I3, H)
    assert depth == pytest.approx(0.03)
    # Pushing box 1 towards box 2 deepens the overlap.
    assert g_t == pytest.approx([1.0, 0.0, 0.0])


def test_separated_boxes_report_the_gap():
    depth, g_t, g_r = box_box([0, 0, 0], I3, H, [0.25, 0, 0], I3, H)
    assert depth == pytest.approx(-0.05)
    assert not g_t.any() and not g_r.any()


def test_rotated_box_overlap_uses_the_minimum_axis():
    # Box 2 turned 45 deg about z: its corner reaches 0.1 * sqrt(2) towards box 1.
    R = rotation_about([0, 0, 1], np.pi / 4)
    c2 = np.array([0.1 + 0.1 * np.sqrt(2) - 0.02, 0.0, 0.0])
    depth, _, _ = box_box([0, 0, 0], I3, H, c2, R, H)
    assert depth == pytest.approx(0.02, abs=1e-12)


def test_overlap_matrix_is_box_box_for_every_pair():
    rng = np.random.default_rng(5)
    samples = [[_random_box(rng, 0.25) for _ in range(6)] for _ in range(4)]
    other = [_random_box(rng, 0.25) for _ in range(5)]
    c = np.array([[b[0] for b in row] for row in samples])
    R = np.array([[b[1] for b in row] for row in samples])
    h = np.array([b[2] for b in samples[0]])
    oc, oR, oh = (np.array([b[k] for b in other]) for k in range(3))
    got = overlap_matrix(c, R, h, oc, oR, oh)
    want = [
        [[box_box(c[s, b], R[s, b], h[b], oc[o], oR[o], oh[o])[0] > 0 for o in range(5)]
         for b in range(6)]
        for s in range(4)
    ]  # fmt: skip
    np.testing.assert_array_equal(got, want)
    assert 0 < got.sum() < got.size  # both kinds of pair were drawn


def test_sat_gap_never_exceeds_true_distance():
    rng = np.random.default_rng(3)
    for _ in range(200):
        c1, R1, h1 = _random_box(rng, 0.3)
        c2, R2, h2 = _random_box(rng, 0.3)
        gap = -box_box(c1, R1, h1, c2, R2, h2)[0]
        if gap <= 0:
            continue
        # Upper bound on the true distance: closest pair among dense surface samples.
        p1 = c1 + (rng.uniform(-1, 1, (200, 3)) * h1) @ R1.T
        d_upper = min(segment_box(p, p, c2, R2, h2)[0] for p in p1)
        assert gap <= d_upper + 1e-9


def test_sat_gradient_matches_finite_differences():
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(400):
        c1, R1, h1 = _random_box(rng)
        c2, R2, h2 = _random_box(rng)
        depth, g_t, g_r = box_box(c1, R1, h1, c2, R2, h2)
        if depth < 1e-3:
            continue
        e = 1e-7
        for d in range(3):
            dd = np.zeros(3)
            dd[d] = e
            ft = box_box(c1 + dd, R1, h1, c2, R2, h2)[0] - box_box(c1 - dd, R1, h1, c2, R2, h2)[0]
            fr = (
                box_box(c1, _expm(dd) @ R1, h1, c2, R2, h2)[0]
                - box_box(c1, _expm(-dd) @ R1, h1, c2, R2, h2)[0]
            )
            assert ft / (2 * e) == pytest.approx(g_t[d], abs=1e-5)
            assert fr / (2 * e) == pytest.approx(g_r[d], abs=1e-5)
        checked += 1
    assert checked > 100


def test_segment_parallel_to_a_face_at_known_distance():
    sd, s, x, n = segment_box([-0.05, 0.0, 0.25], [0.05, 0.0, 0.25], [0, 0, 0], I3, H)
    assert sd == pytest.approx(0.15)
    assert n == pytest.approx([0, 0, 1])


def test_segment_past_an_edge_gets_the_edge_distance():
    # Line x = y = 0.2 along z: nearest box point is the edge (0.1, 0.1, z).
    sd, *_ = segment_box([0.2, 0.2, -1.0], [0.2, 0.2, 1.0], [0, 0, 0], I3, H)
    assert sd == pytest.approx(np.sqrt(2) * 0.1)


def test_segment_through_the_centre_has_depth_minus_half_extent():
    sd, s, *_ = segment_box([-1.0, 0, 0], [1.0, 0, 0], [0, 0, 0], I3, np.array([0.3, 0.1, 0.2]))
    assert sd == pytest.approx(-0.1)
    assert s == pytest.approx(0.5, abs=0.2)


def test_segment_distance_matches_brute_force_and_its_gradient():
    rng = np.random.default_rng(1)
    s_grid = np.linspace(0.0, 1.0, 20001)
    for _ in range(200):
        c, R, h = _random_box(rng)
        p0, p1 = rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.3
        sd, _, x, n = segment_box(p0, p1, c, R, h)
        local = (p0 + s_grid[:, None] * (p1 - p0) - c) @ R
        q = np.abs(local) - h
        brute = (np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(1), 0)).min()
        assert sd == pytest.approx(brute, abs=1e-4)
        e = 1e-7
        for d in range(3):
            dd = np.zeros(3)
            dd[d] = e
            ft = segment_box(p0, p1, c + dd, R, h)[0] - segment_box(p0, p1, c - dd, R, h)[0]
            fr = (
                segment_box(p0, p1, c, _expm(dd) @ R, h)[0]
                - segment_box(p0, p1, c, _expm(-dd) @ R, h)[0]
            )
            assert ft / (2 * e) == pytest.approx(-n[d], abs=1e-4)
            assert fr / (2 * e) == pytest.approx(-np.cross(x - c, n)[d], abs=1e-4)


def test_boxes_inflate_and_corners():
    b = Boxes(np.zeros((1, 3)), I3[None], H[None]).inflated(0.05)
    assert b.half_extents[0] == pytest.approx([0.15, 0.15, 0.15])
    assert np.abs(b.corners()[0]).max() == pytest.approx(0.15)


def test_slab_prefilter_never_rejects_a_near_segment():
    from hmpo.planner.geometry import segment_near_box

    rng = np.random.default_rng(5)
    rejected = 0
    for _ in range(2000):
        c, R, h = _random_box(rng)
        p0, p1 = rng.normal(size=3) * 0.4, rng.normal(size=3) * 0.4
        pad = rng.uniform(0.0, 0.1)
        if not segment_near_box(p0, p1, c, R, h, pad):
            rejected += 1
            assert segment_box(p0, p1, c, R, h)[0] > pad
    assert rejected > 200


def test_certificate_minimum_is_every_pairs_minimum():
    # The certificate's kernel stops a pair's SAT early and skips far bones: its per-sample
    # minima must still be the minimum over every pair, computed pair by pair in full.
    from hmpo.planner.checks import _min_distances

    rng = np.random.default_rng(11)
    n_samples, n_boxes, n_obs, n_bones = 12, 7, 9, 5
    rows = [[_random_box(rng, 0.3) for _ in range(n_boxes)] for _ in range(n_samples)]
    c = np.array([[b[0] for b in row] for row in rows])
    R = np.array([[b[1] for b in row] for row in rows])
    h = np.array([b[2] for b in rows[0]])
    other = [_random_box(rng, 0.6) for _ in range(n_obs)]
    oc, oR, oh = (np.array([b[k] for b in other]) for k in range(3))
    allowed = rng.random((n_boxes, n_obs)) < 0.5
    seg = rng.normal(size=(n_samples, n_bones, 2, 3)) * 0.9
    radius = 0.05
    ds, dh = np.empty(n_samples), np.full(n_samples, np.inf)
    _min_distances(c, R, h, oc, oR, oh, allowed, seg, radius, ds, dh)
    for s in range(n_samples):
        gaps = [-box_box(c[s, b], R[s, b], h[b], oc[o], oR[o], oh[o])[0]
                for b in range(n_boxes) for o in range(n_obs) if allowed[b, o]]  # fmt: skip
        bones = [segment_box(seg[s, k, 0], seg[s, k, 1], c[s, b], R[s, b], h[b])[0] - radius
                 for b in range(n_boxes) for k in range(n_bones)]  # fmt: skip
        assert ds[s] == min(gaps)
        assert dh[s] == min(bones)
    assert (ds < 0).any() and (ds > 0).any()  # penetrating and separated samples both drawn
    assert (dh < 0).any() and (dh > 0).any()
