"""Metrics and losses against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hmpo.models.losses import action_loss, joint_distance_loss, occlusion_loss
from hmpo.models.metrics import (
    accuracy,
    error_distance,
    occluded_frames,
    relative_reduction,
    summarize,
)


def test_error_distance_by_hand():
    pred = torch.zeros(1, 2, 3, 3)
    truth = torch.zeros(1, 2, 3, 3)
    truth[0, 0, 0] = torch.tensor([3.0, 4.0, 0.0])  # 5
    truth[0, 0, 1] = torch.tensor([0.0, 0.0, 1.0])  # 1
    truth[0, 0, 2] = torch.tensor([100.0, 0.0, 0.0])  # invalid: ignored
    valid = torch.tensor([[[True, True, False], [False, False, False]]])
    err = error_distance(pred, truth, valid)
    assert err[0, 0].item() == pytest.approx(3.0)  # (5 + 1) / 2
    assert math.isnan(err[0, 1].item())  # no ground truth at that horizon


def test_joint_loss_is_mean_distance_over_valid_joints():
    pred = torch.zeros(1, 1, 2, 3)
    batch = {
        "future_joints": torch.tensor([[[[0.0, 3.0, 4.0], [1.0, 0.0, 0.0]]]]),
        "future_joints_valid": torch.tensor([[[True, True]]]),
        "future_pad": torch.tensor([[False]]),
    }
    assert joint_distance_loss(pred, batch).item() == pytest.approx(3.0, abs=1e-6)
    batch["future_pad"] = torch.tensor([[True]])
    assert joint_distance_loss(pred, batch).item() == 0.0


def test_action_and_occlusion_losses_ignore_unknown_targets():
    logits = torch.tensor([[0.0, 0.0], [5.0, -5.0]])
    assert action_loss(logits, torch.tensor([0, -1])).item() == pytest.approx(math.log(2))
    assert action_loss(logits, torch.tensor([-1, -1])).item() == 0.0
    occ = torch.zeros(1, 1, 3)
    vis = torch.tensor([[[1.0, 0.0, -1.0]]])
    assert occlusion_loss(occ, vis).item() == pytest.approx(math.log(2))


def test_accuracy_and_occluded_frames():
    assert accuracy(np.array([1, 2, 3, 0]), np.array([1, 0, -1, 0])) == pytest.approx(200 / 3)
    assert accuracy(np.array([1]), np.array([-1])) is None
    vis = torch.ones(3, 2, 4, dtype=torch.bool)
    vis[0, -1, 1] = False  # augmented, a joint hidden now: occluded
    vis[1, 0, 1] = False  # hidden only in the past: visible
    vis[2, -1, 0] = False  # original frame with a lost joint: visible
    aug = torch.tensor([True, True, False])
    assert occluded_frames(vis, aug).tolist() == [True, False, False]


def test_summarize_by_hand():
    # 4 samples, 2 horizons (the last is 3 s), folds 0 and 1, sample 3 occluded.
    err = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [np.nan, 1.0]])
    occluded = np.array([False, False, False, True])
    fold = np.array([0, 0, 1, 1])
    s = summarize(err, occluded, fold, (1.5, 3.0), np.array([1, 1, 0, 2]), np.array([1, 0, 0, 2]))
    assert s["err_cm_3s_mean"] == pytest.approx(55.0)
    assert s["err_cm_3s_std"] == pytest.approx(np.std([20, 40, 60, 100], ddof=1))
    assert s["err_cm_by_horizon"] == pytest.approx([30.0, 55.0])  # the NaN is left out
    assert s["err_cm_3s_mean_occluded"] == pytest.approx(100.0)
    assert s["err_cm_3s_mean_visible"] == pytest.approx(40.0)
    assert s["err_cm_3s_by_fold"] == pytest.approx([30.0, 80.0])
    assert s["accuracy"] == pytest.approx(75.0)
    assert s["accuracy_by_fold"] == pytest.approx([50.0, 100.0])
    assert s["accuracy_std"] == pytest.approx(np.std([50.0, 100.0], ddof=1))
    assert s["accuracy_occluded"] == pytest.approx(100.0)
    assert relative_reduction(31.8, 51.6) == pytest.approx(38.4, abs=0.1)
    assert relative_reduction(1.0, None) is None


def test_pooled_errors_count_every_joint_once_not_every_frame():
    """Two frames: one with a single counted joint 10 cm off, one with three joints 1 cm
    off. Pooled over joints the mean is (10 + 3) / 4 cm; a frame mean would give 5.5."""
    from hmpo.models.metrics import error_sums, pooled_error_cm

    truth = torch.zeros(2, 1, 3, 3)
    pred = truth.clone()
    pred[0, 0, 0, 0] = 0.10
    pred[1, 0, :, 1] = 0.01
    valid = torch.tensor([[[True, False, False]], [[True, True, True]]])
    sums, counts = error_sums(pred, truth, valid)
    assert counts.tolist() == [[1], [3]]
    both = np.array([True, True])
    assert pooled_error_cm(sums.numpy(), counts.numpy(), both)[0] == pytest.approx(13.0 / 4)
    assert pooled_error_cm(sums.numpy(), counts.numpy(), np.array([False, False])) == [None]


def test_joint_split_groups_by_the_current_frames_visibility():
    from hmpo.models.fold_work import joint_split

    truth = torch.zeros(1, 2, 3, 3)
    pred = truth.clone()
    pred[..., 0] = torch.tensor([0.01, 0.20, 0.03])  # per joint, both horizons
    visible = torch.tensor([[[False, False, False], [True, False, True]]])  # (N, H, J)
    batch = {"future_joints": truth, "skeleton_visible": visible}
    split = joint_split(pred, batch, torch.ones(1, 2, 3, dtype=torch.bool))
    assert split["hidden_n"].tolist() == [[1, 1]]
    assert split["measured_n"].tolist() == [[2, 2]]
    torch.testing.assert_close(split["hidden_sum"], torch.full((1, 2), 0.20, dtype=torch.float64))
    torch.testing.assert_close(split["measured_sum"], torch.full((1, 2), 0.04, dtype=torch.float64))


def test_robot_free_twins_are_the_original_samples_of_the_occluded_frames():
    from hmpo.models.metrics import robot_free_twins

    # Frames 0-2, each as an original and an augmented sample; frame 1's augmented one is
    # occluded, frame 2's original one is marked occluded too (it cannot be: no robot).
    frames = np.array([0, 0, 1, 1, 2, 2])
    augmented = np.array([False, True, False, True, False, True])
    occluded = np.array([False, False, False, True, True, False])
    assert robot_free_twins(frames, augmented, occluded).tolist() == [
        False, False, True, False, False, False,
    ]  # fmt: skip
    assert not robot_free_twins(frames, augmented, np.zeros(6, dtype=bool)).any()
