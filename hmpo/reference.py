"""The one place for the figures hmpo compares itself against.

The paper's ("HMPO: Human Motion Prediction in Occluded Environments for Safe Motion
Planning", Park & Manocha) numbers, each with where in the paper it comes from, and the
real Kinect recordings' motion figures the demo dataset is held to. Reports, benchmarks
and tests import them from here; none of them writes such a number itself. Rules (the
``occluded`` threshold in :mod:`hmpo.skeletons`, the verdict rule in
:mod:`hmpo.models.report`) are not figures and live beside the code that applies them.
"""

from __future__ import annotations

# Paper, Table I: error distance d_err at 3 s (cm) by model and dataset; the tracking + EKF
# baseline is given on Occlusion MoCap only.
PAPER_TABLE_I = {
    "ekf": {"Occlusion MoCap": 51.6},
    "baseline": {"UTKinect": 91.3, "Watch-n-Patch": 116.0, "Occlusion MoCap": 64.0},
    "hmpo": {"UTKinect": 61.9, "Watch-n-Patch": 76.8, "Occlusion MoCap": 31.8},
}

# Paper, Table II (the action-class table): action accuracy (%) on occluded frames of the
# Occlusion dataset, by model.
PAPER_ACCURACY_OCCLUDED = {"baseline": 19.7, "hmpo": 36.6}

# The paper's effects behind its claims, in their units: relative reduction of the 3 s error
# (Table I, Occlusion MoCap: HMPO 31.8 cm vs tracking + EKF 51.6 cm and the baseline 64.0 cm)
# and relative gain of action accuracy on occluded frames of the Occlusion dataset (Table II:
# HMPO 36.6% vs the baseline 19.7%). The closed loop's claims (section 6) use the same sizes.
PAPER = {
    "hmpo_vs_ekf_pct": 38.0,
    "hmpo_vs_baseline_pct": 50.0,
    "accuracy_occluded_gain_pct": 86.0,
}

# Real Kinect recordings, for the demo dataset's motion (issue 11): figures of
# hmpo.loaders.motion.motion_statistics (None: not measured); the goal is each demo figure
# within `band` of it (hmpo.loaders.motion.compare_motion).
REAL_MOTION = {
    "source": "UTKinect-Action3D, 20 sequences, measured with hmpo.loaders.motion.motion_statistics",
    "band": (0.7, 1.4),
    "zero_velocity_cm_by_horizon": {"0.5": 19.6, "1.0": 32.4, "2.0": 50.4, "3.0": 61.2},
    "joint_speed_median": 0.44,
    "joint_speed_p90": 1.22,
    "root_speed_median": 0.22,
    "root_speed_p90": 0.96,
    "moving_share": 0.43,
}
