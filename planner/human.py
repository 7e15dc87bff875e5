"""The human obstacle: predicted joint trajectories, capsules per bone, confidence-scaled radii.

A :class:`HumanPrediction` is what a predictor hands the planner every cycle: joint positions
at a few future times (the paper: 6 points, 0.5 s apart, over 3 s) in the robot base frame,
optionally with a per-joint confidence in [0, 1]. Between time points joints move linearly;
before the first point and after the last they hold still. Each bone (a pair of joints of
the skeleton's :class:`~hmpo.skeletons.JointSet`) becomes a capsule whose radius follows the
paper: ``r_j = (1 - a_j) r0 + a_j r1`` with ``a_j`` the mean confidence of its two joints.

:class:`HumanMotion` is a recorded skeleton sequence (the "true" human of a scene) and
:meth:`HumanMotion.constant_velocity_prediction` is a simple stand-in predictor for benches
and tests, until the learned predictor is plugged in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def capsule_radius(alpha: np.ndarray, r0: float, r1: float) -> np.ndarray:
    """Paper eq.: r = (1 - alpha) r0 + alpha r1 (alpha = 0: occluded, r0; 1: tracked, r1)."""
    if r0 < r1:
        raise ValueError("the paper requires r0 >= r1")
    alpha = np.clip(np.asarray(alpha, dtype=np.float64), 0.0, 1.0)
    return (1.0 - alpha) * r0 + alpha * r1


def interpolate_frames(times: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation of values (K, ...) given at times (K,) to t (S,), clamped."""
    t = np.clip(np.asarray(t, dtype=np.float64), times[0], times[-1])
    if len(times) == 1:
        return np.repeat(values[:1], len(t), axis=0)
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    w = (t - times[i]) / (times[i + 1] - times[i])
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    return (1.0 - w) * values[i] + w * values[i + 1]


@dataclass
class HumanPrediction:
    """Predicted joints (K, J, 3) in base_link at absolute ``times`` (K,), with optional
    confidences (K, J) in [0, 1] and the skeleton's bones (pairs of joint indices)."""

    times: np.ndarray
    joints: np.ndarray
    bones: tuple[tuple[int, int], ...]
    confidence: np.ndarray | None = None

    def joints_at(self, t: np.ndarray) -> np.ndarray:
        """Joint positions (S, J, 3) at times t (S,)."""
        return interpolate_frames(self.times, self.joints, t)

    def confidence_at(self, t: np.ndarray) -> np.ndarray | None:
        """Joint confidences (S, J) at times t, or None when the predictor gives none."""
        if self.confidence is None:
            return None
        return interpolate_frames(self.times, self.confidence, t)

    def capsules_at(
        self, t: np.ndarray, r0: float, r1: float, use_confidence: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Capsule segments (S, nb, 2, 3) and radii (S, nb) at times t.

        Without confidences (or ``use_confidence=False``, the baseline planner) every capsule
        has the fixed radius ``r1``.
        """
        joints = self.joints_at(t)
        bones = np.asarray(self.bones, dtype=np.intp)
        seg = np.stack([joints[:, bones[:, 0]], joints[:, bones[:, 1]]], axis=2)
        conf = self.confidence_at(t)
        if conf is None or not use_confidence:
            radius = np.full(seg.shape[:2], float(r1))
        else:
            alpha = 0.5 * (conf[:, bones[:, 0]] + conf[:, bones[:, 1]])
            radius = capsule_radius(alpha, r0, r1)
        return np.ascontiguousarray(seg), np.ascontiguousarray(radius)


@dataclass
class HumanMotion:
    """A recorded skeleton: joints (T, J, 3) in base_link at ``timestamps`` (T,), in seconds."""

    timestamps: np.ndarray
    joints: np.ndarray
    bones: tuple[tuple[int, int], ...]

    def at(self, t: np.ndarray) -> np.ndarray:
        """Joint positions (S, J, 3) at times t (linear between frames, held at the ends)."""
        return interpolate_frames(self.timestamps, self.joints, np.atleast_1d(t))

    def max_joint_speed(self) -> float:
        """Largest joint speed (m/s) of the recording: with linear interpolation between
        frames, no point of any bone moves faster than this."""
        if len(self.timestamps) < 2:
            return 0.0
        v = np.diff(self.joints, axis=0) / np.diff(self.timestamps)[:, None, None]
        return float(np.linalg.norm(v, axis=-1).max())

    def oracle_prediction(
        self, t_now: float, horizon: float = 3.0, step: float = 0.5
    ) -> HumanPrediction:
        """The true future at t_now + step, ..., t_now + horizon (plus t_now), confidence 1."""
        times = t_now + np.arange(0.0, horizon + 1e-9, step)
        joints = self.at(times)
        return HumanPrediction(times, joints, self.bones, np.ones(joints.shape[:2]))

    def constant_velocity_prediction(
        self,
        t_now: float,
        horizon: float = 3.0,
        step: float = 0.5,
        visible: np.ndarray | None = None,
        hidden_confidence: float = 0.2,
        decay: float = 1.0,
        history: float = 0.25,
    ) -> HumanPrediction:
        """Move the current pose with the body's mean horizontal velocity (last ``history`` s).

        The whole skeleton translates rigidly: extrapolating each joint on its own would fling
        swinging hands metres away within 3 s. Confidence: 1 for a joint seen now
        (``visible``, default all), ``hidden_confidence`` for one the robot hides, both
        shrinking linearly by ``decay`` over the horizon, so far predictions get the larger
        capsules. A stand-in for the learned predictor.
        """
        now = self.at(np.array([t_now]))[0]
        past = self.at(np.array([max(t_now - history, float(self.timestamps[0]))]))[0]
        span = max(min(history, t_now - float(self.timestamps[0])), 1e-6)
        vel = (now - past).mean(axis=0) / span
        vel[2] = 0.0
        offsets = np.arange(0.0, horizon + 1e-9, step)
        joints = now[None] + offsets[:, None, None] * vel[None, None]
        seen = np.ones(now.shape[0]) if visible is None else np.asarray(visible, dtype=float)
        base = seen + (1.0 - seen) * hidden_confidence
        conf = base[None] * (1.0 - decay * offsets[:, None] / max(horizon, 1e-9))
        return HumanPrediction(t_now + offsets, joints, self.bones, np.clip(conf, 0.0, 1.0))
