"""renderers: the Fetch drawn into dataset frames on demand (see docs/architecture.md).

Datasets store only joint angles; every image a sample needs is rendered here inside the
torch Dataset: the frame with the robot composited by depth (colour and depth streams, each
with its own intrinsics and the depth-to-colour offset), the robot alone on white (occlusion
colour and depth), the robot mask and per-link ids, and per-joint occlusion of the skeleton.

- :class:`RobotRenderer` -- ``render_layer`` / ``render_layers`` / ``render_frame``; lazy per
  process, pickles as its parameters (DataLoader workers build their own). ``detail`` picks
  the meshes (``robot_adapter``: low / fine (default) / full).
- :class:`RobotLayer` (the robot alone in one camera), :func:`composite` ->
  :class:`FrameRender`, :func:`joint_occlusion` -> :class:`JointState` per joint,
  :class:`Roi` (render a crop window, optionally resized, directly), :func:`depth_to_u16` /
  :func:`depth_to_u8` (image views of float depth).
- :class:`TinyRendererReference` -- pybullet's TinyRenderer on the full meshes with matrices
  derived from a :class:`~hmpo.camera.PinholeCamera`: the reference of tests and benchmarks.
- ``hmpo.renderers.preview`` -- ``hmpo preview``, a PNG contact sheet of rendered frames.

The hot loop is a numba z-buffer rasterizer (``raster.py``) over chunked meshes
(``mesh.py``), with compositing and occlusion kernels beside it; OpenCV does the bulk copies.
"""

from hmpo.renderers.compositing import (
    DEFAULT_BACKGROUND_DEPTH,
    FrameRender,
    composite,
    depth_to_u8,
    depth_to_u16,
)
from hmpo.renderers.layer import MeshRasterizer, RobotLayer
from hmpo.renderers.mesh import MeshPart, PackedMesh
from hmpo.renderers.reference import TinyRendererReference
from hmpo.renderers.renderer import RobotRenderer
from hmpo.renderers.roi import Roi
from hmpo.renderers.sampling import sample_arm_in_view
from hmpo.renderers.skeleton_occlusion import JointState, joint_occlusion

__all__ = [
    "DEFAULT_BACKGROUND_DEPTH",
    "FrameRender",
    "JointState",
    "MeshPart",
    "MeshRasterizer",
    "PackedMesh",
    "RobotLayer",
    "RobotRenderer",
    "Roi",
    "TinyRendererReference",
    "composite",
    "depth_to_u8",
    "depth_to_u16",
    "joint_occlusion",
    "sample_arm_in_view",
]
