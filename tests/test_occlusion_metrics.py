"""The occlusion head's scores: rank AUC with ties, Brier skill over a training base rate,
and the per-horizon scores over joints with known visibility."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.models.metrics import brier_skill, hidden_rate, occlusion_auc, occlusion_scores


def test_auc_perfect_reversed_ties_and_one_class():
    hidden = np.array([0, 0, 1, 1], dtype=bool)
    assert occlusion_auc([0.1, 0.2, 0.8, 0.9], hidden) == 1.0
    assert occlusion_auc([0.9, 0.8, 0.2, 0.1], hidden) == 0.0
    assert occlusion_auc([0.5, 0.5, 0.5, 0.5], hidden) == 0.5
    assert occlusion_auc([0.3, 0.7], [True, True]) is None
    assert occlusion_auc([0.3, 0.7], [False, False]) is None


def test_auc_worked_example_with_a_tie():
    # Pairs (hidden, seen): (0.8 > 0.1), (0.8 > 0.4), (0.4 = 0.4: half), (0.4 > 0.1): 3.5 / 4.
    prob = [0.1, 0.4, 0.4, 0.8]
    hidden = [False, False, True, True]
    assert occlusion_auc(prob, hidden) == pytest.approx(0.875)
    # Independent of how the scores are stored (2-D arrays are flattened).
    assert occlusion_auc(np.reshape(prob, (2, 2)), np.reshape(hidden, (2, 2))) == 0.875


def test_brier_skill_worked_example_and_base_rate():
    hidden = np.array([1, 0, 0, 0], dtype=bool)
    # Brier 0.015; the base rate 0.25's Brier (0.5625 + 3 x 0.0625) / 4 = 0.1875.
    assert brier_skill([0.9, 0.1, 0.2, 0.0], hidden, 0.25) == pytest.approx(1 - 0.015 / 0.1875)
    assert brier_skill(np.full(4, 0.25), hidden, 0.25) == pytest.approx(0.0)
    assert brier_skill(hidden.astype(float), hidden, 0.25) == pytest.approx(1.0)
    # A training base rate that differs from the validation rate: predicting the
    # validation rate itself then beats the reference (skill > 0).
    assert brier_skill(np.full(4, 0.25), hidden, 0.5) == pytest.approx(1 - 0.1875 / 0.25)
    assert brier_skill([0.0, 0.0], [False, False], 0.0) is None  # exact reference
    assert brier_skill([0.2], [True], np.nan) is None
    assert brier_skill([], [], 0.3) is None


def test_hidden_rate_and_per_horizon_scores_skip_unknown_joints():
    # (N=4, K=2, J=2): horizon 0 ranks perfectly; horizon 1 has one unknown joint that a
    # wrong score on would break the ranking if it were counted.
    vis = np.array(
        [
            [[1, 1], [1, -1]],
            [[0, 1], [0, 1]],
            [[1, 0], [1, 0]],
            [[-1, -1], [0, 1]],
        ]
    )
    prob = np.where(vis == 0, 0.9, 0.1)
    prob[0, 1, 1] = 0.99  # unknown: ignored
    assert hidden_rate(vis) == pytest.approx([2 / 6, 3 / 7])
    assert hidden_rate(np.full((2, 1, 3), -1)) == [None]
    base = np.tile([0.3, 0.4], (4, 1))
    scores = occlusion_scores(prob, vis, base)
    assert scores["auc"] == [1.0, 1.0]
    h1 = vis[:, 1][vis[:, 1] >= 0] == 0
    p1 = prob[:, 1][vis[:, 1] >= 0]
    assert scores["brier_skill"][1] == pytest.approx(brier_skill(p1, h1, 0.4))
    assert scores["brier_skill"][0] > 0.9
