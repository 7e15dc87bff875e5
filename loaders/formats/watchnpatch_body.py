"""Watch-n-Patch ``body.mat``: read the skeletons (fast walker, SciPy fallback) and build it.

Layout (MATLAB view): ``body{f, s}`` is a struct with ``isBodyTracked`` and
``joints``; ``joints{k}`` is a struct with ``trackingState``, ``camera`` (3x1 m),
``color`` (2x1 px), ``depth`` (2x1 px), ``rotation`` (4x1) and ``pcloud`` (1x3, mm
[?]). Readers also accept 1x1 cell wrappers around the slot struct and the joints
cell, and empty slots (untracked).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmpo.loaders.formats.common import load_mat, mat_variable
from hmpo.loaders.formats.mat5 import BodyArrays, MatLayoutError, read_body
from hmpo.loaders.sequence import DatasetFormatError

N_SLOTS = 6


def read_body_file(path: Path, shown: str, n_joints: int = 25) -> BodyArrays:
    """Tracked flags, joint states and camera-space joints of a ``body.mat``."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise DatasetFormatError(shown, "MAT file is missing") from None
    except OSError as e:
        raise DatasetFormatError(shown, f"cannot read file: {e}") from e
    try:
        body = read_body(data, n_joints)
    except MatLayoutError:
        return read_body_scipy(path, shown, n_joints)
    if body is None:
        raise DatasetFormatError(shown, "MAT file has no variable 'body'")
    return body


def _unwrap(value) -> np.ndarray:
    value = np.asarray(value)
    while value.dtype == object and value.size == 1:
        value = np.asarray(value.flat[0])
    return value


def read_body_scipy(path: Path, shown: str, n_joints: int = 25) -> BodyArrays:
    """The reference reader, through ``scipy.io.loadmat`` (slow, any MAT v5 layout)."""
    body = mat_variable(load_mat(path, shown), "body", shown)
    if body.dtype != object or body.ndim != 2:
        raise DatasetFormatError(shown, f"'body' is not a frames x slots cell array ({body.shape})")
    n_frames, n_slots = body.shape
    tracked = np.zeros((n_frames, n_slots), dtype=bool)
    states = np.zeros((n_frames, n_slots, n_joints), dtype=np.int8)
    camera = np.full((n_frames, n_slots, n_joints, 3), np.nan)
    for f in range(n_frames):
        for s in range(n_slots):
            where = f"body{{{f + 1},{s + 1}}}"
            slot = _unwrap(body[f, s])
            if slot.size == 0:
                continue
            if slot.dtype.names is None or not {"isBodyTracked", "joints"} <= set(slot.dtype.names):
                raise DatasetFormatError(
                    shown, f"{where} is not a struct with isBodyTracked, joints"
                )
            record = slot.flat[0]
            flag = np.asarray(record["isBodyTracked"], dtype=np.float64).ravel()
            if not flag.size or not flag[0]:
                continue
            tracked[f, s] = True
            joints = _unwrap(record["joints"])
            if joints.dtype != object or joints.size != n_joints:
                raise DatasetFormatError(shown, f"{where}.joints is not a {n_joints}-cell")
            for k, joint in enumerate(joints.ravel(order="F")):
                joint = _unwrap(joint)
                names = joint.dtype.names or ()
                if "trackingState" not in names or "camera" not in names:
                    raise DatasetFormatError(
                        shown, f"{where}.joints{{{k + 1}}} lacks trackingState/camera"
                    )
                rec = joint.flat[0]
                xyz = np.asarray(rec["camera"], dtype=np.float64).ravel()
                state = np.asarray(rec["trackingState"], dtype=np.float64).ravel()
                if xyz.size != 3 or state.size != 1:
                    raise DatasetFormatError(
                        shown, f"{where}.joints{{{k + 1}}}: bad camera/state size"
                    )
                states[f, s, k], camera[f, s, k] = int(state[0]), xyz
    return BodyArrays(tracked, states, camera)


def _joint(state: int, camera: np.ndarray, color: np.ndarray, depth: np.ndarray) -> dict:
    return {
        "trackingState": np.array([[float(state)]]),
        "camera": camera.reshape(3, 1),
        "color": color.reshape(2, 1),
        "depth": depth.reshape(2, 1),
        "rotation": np.zeros((4, 1)),
        "pcloud": (camera * 1000.0).reshape(1, 3),
    }


def build_body(
    n_rows: int,
    rows: np.ndarray,
    states: np.ndarray,
    camera: np.ndarray,
    color: np.ndarray,
    depth: np.ndarray,
    full_untracked_slots: bool = False,
) -> np.ndarray:
    """The ``body`` cell (n_rows x 6) with slot 0 of ``rows`` tracked, for ``scipy.io.savemat``.

    ``states`` (T, J), ``camera`` (T, J, 3) Kinect space, ``color`` / ``depth``
    (T, J, 2) pixels; NaNs must already be replaced. Untracked slots have an empty
    ``joints`` cell unless ``full_untracked_slots`` (25 all-zero joints, larger).
    """
    n_joints = states.shape[1]
    zero = np.zeros(3)
    empty_joints = np.empty((1, n_joints if full_untracked_slots else 0), dtype=object)
    for k in range(empty_joints.size):
        empty_joints[0, k] = _joint(0, zero, zero[:2], zero[:2])
    untracked = {"isBodyTracked": np.array([[0.0]]), "joints": empty_joints}
    body = np.empty((n_rows, N_SLOTS), dtype=object)
    body.fill(untracked)
    for i, row in enumerate(rows.tolist()):
        joints = np.empty((1, n_joints), dtype=object)
        for k in range(n_joints):
            joints[0, k] = _joint(states[i, k], camera[i, k], color[i, k], depth[i, k])
        body[row, 0] = {"isBodyTracked": np.array([[1.0]]), "joints": joints}
    return body
