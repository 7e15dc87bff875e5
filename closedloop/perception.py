"""What the robot sees and predicts inside the loop.

:class:`HeadCamera` is the head camera over one task: the dataset's frames with the arm
drawn where the executed trajectory had it at each frame's time, per-joint occlusion states
from the renderer (the same probe and parameters as the augmentation's occlusion stage),
and the predictors' input window built by the Dataset's own builder (:mod:`hmpo.loaders.window`:
the same history frames, crops, channels, occluded joints zeroed in the skeleton).

A :class:`Perception` is the loop's ``perceive(t, executed)``: it asks the camera for the
window, runs one predictor (a trained :class:`~hmpo.models.network.HMPONet` variant, a skeleton
baseline such as the EKF, or the oracle) and hands the planner a
:class:`~hmpo.planner.human.HumanPrediction` in base_link: the current pose (joints seen now
where they are, hidden ones at the predictor's first horizon) then one point per horizon,
with per-joint confidences (the network's ``1 - occlusion``; baselines: 1 for a joint seen
now, 0 for a hidden one).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from hmpo.closedloop.tasks import Task
from hmpo.loaders.dataset import OcclusionDataset
from hmpo.loaders.dataset_index import nearest_frames
from hmpo.loaders.window import render_window, window_crops, window_tensors
from hmpo.planner.arm_model import ArmModel
from hmpo.planner.human import HumanPrediction
from hmpo.planner.trajectory import Trajectory
from hmpo.renderers import JointState
from hmpo.renderers.occlusion_probe import OcclusionProbe

# Predictor: window batch (batch of one) -> joints (K, J, 3) colour optical frame, confidence
# (K, J) and the predicted action class (None for predictors without an action head).
Predict = Callable[[dict[str, torch.Tensor]], tuple[np.ndarray, np.ndarray, int | None]]


class HeadCamera:
    """The head camera over one task (see the module docstring)."""

    def __init__(
        self, dataset: OcclusionDataset, task: Task, model: ArmModel, probe: OcclusionProbe
    ) -> None:
        self.dataset, self.task, self.model, self.probe = dataset, task, model, probe
        ix = dataset.index
        s = ix.sequences.index(task.sequence)
        self.start, self.stop = int(ix.sequence_start[s]), int(ix.sequence_stop[s])
        self.times = ix.timestamp[self.start : self.stop] - task.t0
        self.tolerance = float(ix.tolerance[s])  # the Dataset's, for the same padding
        self._states: dict[tuple[int, bytes], np.ndarray] = {}

    def frame_at(self, t: float) -> int:
        """The sequence frame nearest task time ``t`` (clamped to the sequence)."""
        return self.start + int(nearest_frames(self.times, np.array(t), self.tolerance).frame)

    def robot_q(self, q_plan: np.ndarray) -> np.ndarray:
        """The robot's full joint vector (10,) with the arm at ``q_plan``."""
        return self.model.full(np.asarray(q_plan, dtype=np.float64), self.task.scene.reference)[0]

    def joint_states(self, frame: int, q_full: np.ndarray) -> np.ndarray:
        """(J,) renderer states of the recorded joints of ``frame`` with the robot at ``q_full``."""
        key = (int(frame), np.asarray(q_full, dtype=np.float64).tobytes())
        states = self._states.get(key)
        if states is None:
            skel = self.dataset.index.skeleton[frame].astype(np.float64)
            states = self.probe.augmented(np.asarray(q_full)[None], skel[None])[0]
            self._states[key] = states
        return states

    def window(
        self, t: float, executed: Trajectory, channels: tuple[str, ...]
    ) -> dict[str, torch.Tensor]:
        """The predictors' input at task time ``t``, as a batch of one."""
        ds = self.dataset
        times = t + ds.delta_timestamps
        history = nearest_frames(self.times, times, self.tolerance)
        frames = (self.start + history.frame).tolist()
        q_full = [self.robot_q(q) for q in executed.at(times)[0]]
        hidden = np.stack(
            [
                self.joint_states(f, q) == JointState.OCCLUDED
                for f, q in zip(frames, q_full, strict=True)
            ]
        )
        items = list(range(len(frames)))
        if ds.crop_joints == "visible":
            # Around the joints the live robot leaves in view, as the Dataset's augmented rows.
            boxes = ds.visible_boxes(frames, hidden)
            crops = window_crops(
                ds.crop_anchor, items[-1], items, lambda k: ds.crop_of_box(boxes[k])
            )
        else:
            # The crops of the manifest's rows of these frames without jitter (crop_for_frame).
            crops = window_crops(ds.crop_anchor, frames[-1], frames, ds.crop_for_frame)
        images = render_window(
            items,
            lambda k: ds.render_view(frames[k], q_full[k], crops[k], channels=channels),
            channels,
        )
        skeleton = ds.index.skeleton[frames]
        batch = window_tensors(images, skeleton, hidden, history.before, crops, ds.colour_camera)
        return {k: v[None] for k, v in batch.items()}


class Perception:
    """``perceive(t, executed)`` for :func:`hmpo.planner.loop.run_loop` from one predictor.

    Every call's window visibility is kept in :attr:`seen` (cycle -> (J,) bool of the
    current frame) and the predicted action class in :attr:`actions`, for the evaluation.
    """

    def __init__(
        self,
        camera: HeadCamera,
        predict: Predict,
        horizons: tuple[float, ...],
        channels: tuple[str, ...] = (),
    ) -> None:
        self.camera, self.predict = camera, predict
        self.horizons = np.asarray(horizons, dtype=np.float64)
        self.channels = tuple(channels)
        self.seen: list[np.ndarray] = []
        self.actions: list[int | None] = []
        cam = camera.task.scene.camera_pose
        self._R, self._p = cam[:3, :3], cam[:3, 3]

    def __call__(self, t: float, executed: Trajectory) -> HumanPrediction:
        batch = self.camera.window(t, executed, self.channels)
        joints, confidence, action = self.predict(batch)
        self.actions.append(action)
        now = batch["skeleton"][0, -1].numpy().astype(np.float64)
        seen = batch["skeleton_visible"][0, -1].numpy()
        self.seen.append(seen)
        current = np.where(seen[:, None], now, joints[0])
        all_joints = np.concatenate([current[None], joints]) @ self._R.T + self._p
        conf_now = np.where(seen, 1.0, confidence[0])
        conf = np.clip(np.concatenate([conf_now[None], confidence]), 0.0, 1.0)
        times = t + np.concatenate([[0.0], self.horizons])
        return HumanPrediction(times, all_joints, self.camera.task.scene.human.bones, conf)


def network_predictor(net) -> Predict:
    """A trained :class:`~hmpo.models.network.HMPONet`: its joints and ``1 - occlusion``."""
    net.eval()

    def predict(batch: dict[str, torch.Tensor]) -> tuple[np.ndarray, np.ndarray, int]:
        with torch.no_grad():
            out = net(batch)
        joints = out["joints"][0].double().numpy()
        action = int(out["action_logits"][0].argmax())
        return joints, 1.0 - out["occlusion"][0].double().numpy(), action

    return predict


def baseline_predictor(
    name: str, horizons, dt: float, tree, mean_pose, ekf=None, tuned=None
) -> Predict:
    """A skeleton baseline of :mod:`hmpo.models.baselines` (``"ekf"``, ``"ekf_tuned"``,
    ``"constant_velocity"``, ...; a tuned one with its parameters ``tuned``, a
    :class:`~hmpo.models.baselines.TunedBaseline`); confidence 1 for the joints seen now, 0 for the
    others."""
    from hmpo.models.baselines import predict_baseline

    def predict(batch: dict[str, torch.Tensor]) -> tuple[np.ndarray, np.ndarray, None]:
        b = {k: batch[k].double() if k == "skeleton" else batch[k] for k in batch}
        joints = predict_baseline(name, b, horizons, dt, tree, mean_pose, ekf, tuned=tuned)[0]
        seen = batch["skeleton_visible"][0, -1].numpy().astype(np.float64)
        return joints.double().numpy(), np.repeat(seen[None], len(horizons), axis=0), None

    return predict


class OraclePerception:
    """The true future (confidence 1): what a perfect predictor would tell the planner."""

    def __init__(self, camera: HeadCamera, horizons: tuple[float, ...]) -> None:
        self.camera = camera
        self.step = float(horizons[1] - horizons[0]) if len(horizons) > 1 else 0.5
        self.horizon = float(horizons[-1])
        self.seen: list[np.ndarray] = []
        self.actions: list[int | None] = []

    def __call__(self, t: float, executed: Trajectory) -> HumanPrediction:
        cam = self.camera
        frame = cam.frame_at(t)
        q = cam.robot_q(executed.at(np.array([t]))[0][0])
        self.seen.append(cam.joint_states(frame, q) != JointState.OCCLUDED)
        self.actions.append(None)
        return cam.task.scene.human.oracle_prediction(t, self.horizon, self.step)
