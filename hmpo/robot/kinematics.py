"""RobotModel: the one robot model that renderer, augmentation and planner share.

A model is a description plus a spec (:mod:`hmpo.robot.spec`); :func:`load_robot` builds one
by name (``fetch``, ``pr2``, ``panda``) or spec path, and :class:`FetchRobot` / :func:`load_fetch`
are the Fetch's.

Forward kinematics is batched numpy. Every link's transform from its parent is written as
``M0 + Mc cos(q) + Ms sin(q)`` (revolute) or ``M0 + Mp q`` (prismatic) with the 4x4 matrices
precomputed from the URDF origin and axis (Rodrigues: ``R(q) = I + sin q K + (1 - cos q) K^2``),
so one kinematic pass is a handful of elementwise ops plus one stacked 4x4 matmul per link.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .compiled_fk import CompiledChain
from .description import FetchDescription, Joint, RobotDescription
from .spec import RobotSpec, load_spec
from .transforms import look_at_optical, make_transform, skew

if TYPE_CHECKING:
    from .collision import LinkBoxes
    from .meshes import RenderMesh

# The Fetch's names, read from its spec (hmpo/robot/specs/fetch.toml, the one place they are
# written): the joint vector, the arm (planning chain), Fetch's standard "tuck_arm" pose
# (fetch_teleop tuck_arm.py; the arm folded in front of the base, clear of the head camera's
# view), the links from the shoulder onwards (what the planner checks against obstacles) and
# the head camera link.
_FETCH = load_spec("fetch")
JOINT_NAMES: tuple[str, ...] = _FETCH.moving
ARM_JOINT_NAMES: tuple[str, ...] = _FETCH.chain
# The original authors bounded the continuous roll joints to +-pi/2 for their optimiser.
CONTINUOUS_BOUND: float = _FETCH.continuous_bound
TUCKED_ARM: tuple[float, ...] = tuple(_FETCH.default[n] for n in ARM_JOINT_NAMES)
ARM_LINKS: tuple[str, ...] = _FETCH.planner_links
CAMERA_LINK: str = _FETCH.camera_link or ""
# Camera link -> optical frame (z forward, x right, y down): rpy(-pi/2, 0, -pi/2), for a camera
# link with "body" axes (x forward, y left, z up), as the Fetch's head_camera_link.
OPTICAL_FROM_LINK = make_transform(rpy=(-np.pi / 2, 0.0, -np.pi / 2))


@dataclass(frozen=True)
class _Step:
    """One link of the FK pass: parent slot, the local transform's terms, its joint's q slot."""

    link: int
    parent: int
    q_index: int  # -1 for fixed
    m0: np.ndarray
    m1: np.ndarray | None  # cos term (revolute) or q term (prismatic)
    m2: np.ndarray | None  # sin term (revolute)


@dataclass(frozen=True)
class _Pass:
    """The FK steps for some links (pass order), the link slots they leave unset, and the
    revolute steps' terms stacked (q slots (R,), M0/Mc/Ms (R, 4, 4)); ``local_row`` is each
    step's row in that stack, -1 for a fixed or prismatic step."""

    steps: tuple[_Step, ...]
    unset: np.ndarray
    revolute_q: np.ndarray
    m0: np.ndarray
    mc: np.ndarray
    ms: np.ndarray
    local_row: tuple[int, ...]

    @classmethod
    def of(cls, steps: tuple[_Step, ...], unset: np.ndarray) -> _Pass:
        revolute = [s for s in steps if s.q_index >= 0 and s.m2 is not None]
        rows = {id(s): r for r, s in enumerate(revolute)}

        def stack(terms: list[np.ndarray]) -> np.ndarray:
            return np.array(terms, dtype=np.float64).reshape(len(terms), 4, 4)

        return cls(
            steps,
            unset,
            np.array([s.q_index for s in revolute], dtype=np.intp),
            stack([s.m0 for s in revolute]),
            stack([s.m1 for s in revolute]),
            stack([s.m2 for s in revolute]),
            tuple(rows.get(id(s), -1) for s in steps),
        )


def check_spec(spec: RobotSpec, desc: RobotDescription) -> dict[str, float]:
    """Check a spec against its description; return the held joints' values (mimic joints
    follow their leaders). Every failure is a :class:`hmpo.robot.spec.SpecError` naming the
    spec file and the field."""
    where = desc.file_label
    links, joints = desc.links, desc.joints

    def need_link(name: str, field_name: str) -> None:
        if name not in links:
            raise spec.error(
                field_name, f"no link {name!r} in {where} (links: {', '.join(sorted(links))})"
            )

    if spec.camera_link is not None:
        need_link(spec.camera_link, "camera.link")
    for name in spec.moving:
        if name not in joints:
            raise spec.error(
                "joints.moving", f"no joint {name!r} in {where} (movable joints: "
                f"{', '.join(sorted(n for n, j in joints.items() if j.type != 'fixed'))})",
            )  # fmt: skip
        j = joints[name]
        if j.type == "fixed":
            raise spec.error("joints.moving", f"joint {name!r} is fixed in {where}")
        if j.mimic is not None:
            raise spec.error(
                "joints.moving", f"joint {name!r} mimics {j.mimic[0]!r}; move its leader instead"
            )
        if j.type != "continuous" and (j.lower is None or j.upper is None):
            raise spec.error("joints.moving", f"joint {name!r} has no limits in {where}")
        if j.velocity is None:
            raise spec.error("joints.moving", f"joint {name!r} has no velocity limit in {where}")

    def ancestors(link: str) -> list[str]:
        out = [link]
        while out[-1] in desc.parent_joint:
            out.append(desc.parent_joint[out[-1]].parent)
        return out

    for k, name in enumerate(spec.chain):
        if name not in spec.moving:
            raise spec.error("joints.chain", f"{name!r} is not in joints.moving")
        if k and joints[spec.chain[k - 1]].child not in ancestors(joints[name].parent):
            raise spec.error(
                "joints.chain", f"{name!r} is not below {spec.chain[k - 1]!r}: the chain must be "
                "one serial path of joints, in order from the base to the tip",
            )  # fmt: skip
    first, last = joints[spec.chain[0]].child, joints[spec.chain[-1]].child
    need_link(spec.end_effector, "links.end_effector")
    if last not in ancestors(spec.end_effector):
        raise spec.error(
            "links.end_effector", f"{spec.end_effector!r} is not moved by the chain's last joint"
            f" {spec.chain[-1]!r}",
        )  # fmt: skip
    for name in spec.planner_links:
        need_link(name, "links.planner")
        if first not in ancestors(name):
            raise spec.error("links.planner", f"{name!r} is not moved by joints.chain")
        if not links[name].collisions:
            raise spec.error(
                "links.planner", f"{name!r} has no <collision> geometry in {where}, so no box"
            )
    # A box the chain moves but the planner does not know would be a static obstacle left
    # where the arm was at the reference configuration.
    for name, link in links.items():
        if link.collisions and first in ancestors(name) and name not in spec.planner_links:
            raise spec.error(
                "links.planner", f"{name!r} moves with joints.chain and has collision geometry:"
                " list it",
            )  # fmt: skip

    boxed = [n for n, link in links.items() if link.collisions]
    arm = [n for n in boxed if n in spec.planner_links]
    body = [n for n in boxed if n not in spec.planner_links]
    for pair in spec.allowed_contacts:
        if not any(spec.contact_allowed(a, b, [pair]) for a in arm for b in body):
            raise spec.error(
                "links.allowed_contacts", f"{list(pair)} matches no pair of a links.planner "
                f"link and another link with <collision> geometry in {where}",
            )  # fmt: skip

    held: dict[str, float] = {}
    used: set[str] = set()
    for name, j in joints.items():
        if j.type == "fixed" or name in spec.moving or j.mimic is not None:
            continue
        match = spec.held_value(name)
        if match is None:
            continue
        value, key = match
        used.add(key)
        if j.type != "continuous" and not (
            (j.lower is None or value >= j.lower) and (j.upper is None or value <= j.upper)
        ):
            raise spec.error(
                f"joints.held.{key}", f"{value} is outside {name!r}'s limits [{j.lower}, {j.upper}]"
            )
        held[name] = value
    for key in spec.held:
        if key in spec.moving:
            raise spec.error(f"joints.held.{key}", "is in joints.moving; a joint moves or is held")
        if key in joints and joints[key].type == "fixed":
            raise spec.error(f"joints.held.{key}", f"joint {key!r} is fixed in {where}")
        if key not in used and not (key in joints and joints[key].mimic is not None):
            raise spec.error(f"joints.held.{key}", f"matches no movable joint of {where}")
    loose = sorted(
        n for n, j in joints.items()
        if j.type != "fixed" and j.mimic is None and n not in spec.moving
        and n not in held
    )  # fmt: skip
    if loose:
        raise spec.error(
            "joints.held", f"joints neither moving nor held: {', '.join(loose)} (give each a "
            "value, or a pattern such as '*_wheel_joint' = 0.0)",
        )  # fmt: skip
    # Mimic joints follow their leaders (only held leaders: the joint vector has no mimics).
    pending = [n for n, j in joints.items() if j.mimic is not None]
    while pending:
        progressed = False
        for name in list(pending):
            leader, multiplier, offset = joints[name].mimic  # type: ignore[misc]
            if leader in spec.moving:
                raise spec.error(
                    "joints.moving", f"{name!r} mimics the moving joint {leader!r}: not supported"
                )
            if leader in held:
                held[name] = multiplier * held[leader] + offset
                pending.remove(name)
                progressed = True
        if not progressed:
            raise spec.error(
                "joints.held", f"mimic joints {pending} follow joints that are not held"
            )
    for name in spec.default:
        if name not in spec.moving:
            raise spec.error(f"joints.default.{name}", "is not in joints.moving")
    return held


class RobotModel:
    """A robot (description + spec) with batched numpy kinematics.

    The joint vector ``q`` has the spec's moving joints in ``joints.moving`` order (the
    manifests' ``robot_q``); poses are in the root link's frame. ``arm_joint_indices`` are the
    planning chain's slots in ``q``; ``default_pose`` is the spec's ``joints.default`` (0
    elsewhere). The dataset camera is ``camera_pose(q)``: a link on the robot or a fixed
    mount on the root.
    """

    def __init__(
        self,
        spec: RobotSpec,
        description: RobotDescription | None = None,
        cache_dir: str | os.PathLike[str] | None = None,
    ) -> None:
        self.spec = spec
        self.name: str = spec.name
        self.description = description if description is not None else RobotDescription(spec)
        self.cache_dir = cache_dir
        desc = self.description
        held = check_spec(spec, desc)
        if not desc.held and held:
            desc.hold(held)
        self.held: dict[str, float] = dict(held)
        self.joint_names: tuple[str, ...] = spec.moving
        self.chain_joint_names: tuple[str, ...] = spec.chain
        self.n_dof: int = len(self.joint_names)
        self.arm_joint_indices: np.ndarray = np.array(
            [self.joint_names.index(n) for n in spec.chain], dtype=np.intp
        )
        lower, upper, vel = [], [], []
        for name in self.joint_names:
            j = desc.joints[name]
            if j.type == "continuous":
                lower.append(-spec.continuous_bound)
                upper.append(spec.continuous_bound)
            else:
                lower.append(j.lower)
                upper.append(j.upper)
            vel.append(j.velocity)
        self.lower: np.ndarray = np.array(lower, dtype=np.float64)
        self.upper: np.ndarray = np.array(upper, dtype=np.float64)
        self.velocity_limits: np.ndarray = np.array(vel, dtype=np.float64)
        for arr in (self.lower, self.upper, self.velocity_limits, self.arm_joint_indices):
            arr.flags.writeable = False

        self.camera_link: str = spec.camera_link if spec.camera_link is not None else desc.root
        self.end_effector: str = spec.end_effector
        self.planner_links: tuple[str, ...] = spec.planner_links
        self.render_detail: str = spec.render_detail
        self.render_cell_m: float | None = spec.render_cell_m
        # Links with geometry, the camera's and the end effector's, and what they hang from.
        wanted = {self.camera_link, self.end_effector}
        keep = set()
        for n, link in desc.links.items():
            if link.visuals or link.collisions or n in wanted:
                cur = n
                while cur not in keep:
                    keep.add(cur)
                    if cur == desc.root:
                        break
                    cur = desc.parent_joint[cur].parent
        self.link_names: tuple[str, ...] = tuple(n for n in desc.links if n in keep)
        self._link_index = {n: i for i, n in enumerate(self.link_names)}
        self.n_links: int = len(self.link_names)
        self._steps = self._build_steps()
        self.arm_link_names: tuple[str, ...] = tuple(
            n for n in self.link_names if n in self.planner_links
        )
        self.body_link_names: tuple[str, ...] = tuple(
            n for n in self.link_names if n not in self.planner_links
        )
        self._camera_offsets = self._stream_offsets()
        q = self.default_pose
        bad = np.flatnonzero((q < self.lower) | (q > self.upper))
        if len(bad):
            name = self.joint_names[int(bad[0])]
            raise spec.error(
                f"joints.default.{name}", f"{q[bad[0]]} is outside its limits "
                f"[{self.lower[bad[0]]}, {self.upper[bad[0]]}]"
                + ("" if name in spec.default else " (not given: 0)"),
            )  # fmt: skip

    def _stream_offsets(self) -> dict[str, np.ndarray]:
        """Per camera stream: the optical frame in the camera link's (or root's) frame."""
        spec = self.spec
        axes = OPTICAL_FROM_LINK if spec.camera_axes == "body" else np.eye(4)
        mount = None
        if spec.camera_mount is not None:
            m = spec.camera_mount
            if m.look_at is not None:
                # look_at gives the optical frame itself; "body" axes then mean nothing more.
                mount, axes = look_at_optical(m.xyz, m.look_at), np.eye(4)
            else:
                mount = make_transform(m.xyz, m.rpy)  # type: ignore[arg-type]
        out = {}
        for stream, xyz in spec.camera_streams.items():
            T = axes.copy()
            if mount is None:
                T[:3, 3] = xyz
            else:
                T = mount @ T
                T[:3, 3] = mount[:3, :3] @ np.asarray(xyz) + mount[:3, 3]
            T.flags.writeable = False
            out[stream] = T
        return out

    # ----------------------------------------------------------------------------- structure
    def _build_steps(self) -> tuple[_Step, ...]:
        desc = self.description
        q_slot = {n: i for i, n in enumerate(self.joint_names)}
        steps = []
        for name in self.link_names:
            if name == desc.root:
                continue
            j = desc.parent_joint[name]
            if j.parent not in self._link_index:
                raise ValueError(f"link {name!r} hangs from {j.parent!r}, which has no slot")
            origin = j.origin
            if j.type == "fixed" or j.name not in q_slot:
                if j.type != "fixed":
                    raise ValueError(f"joint {j.name!r} moves but is not in joints.moving")
                steps.append(
                    _Step(
                        self._link_index[name], self._link_index[j.parent], -1, origin, None, None
                    )
                )
                continue
            axis = j.axis / np.linalg.norm(j.axis)
            if j.type == "prismatic":
                mp = np.zeros((4, 4))
                mp[:3, 3] = origin[:3, :3] @ axis
                m = (origin, mp, None)
            else:
                K = np.zeros((4, 4))
                K[:3, :3] = skew(axis)
                K2 = np.zeros((4, 4))
                K2[:3, :3] = skew(axis) @ skew(axis)
                # origin @ (I + K^2) + origin @ (-K^2) cos(q) + origin @ K sin(q)
                m = (origin @ (np.eye(4) + K2), origin @ (-K2), origin @ K)
            steps.append(
                _Step(self._link_index[name], self._link_index[j.parent], q_slot[j.name], *m)
            )
        return tuple(steps)

    def link_index(self, name: str) -> int:
        """Slot of a link in the ``fk`` output."""
        return self._link_index[name]

    @cached_property
    def default_pose(self) -> np.ndarray:
        """The spec's ``joints.default`` (0 for joints it leaves out); inside all limits.
        The Fetch's: torso at 0, head level (0, 0), arm tucked (:data:`TUCKED_ARM`)."""
        q = np.zeros(self.n_dof)
        for name, value in self.spec.default.items():
            q[self.joint_names.index(name)] = value
        q.flags.writeable = False
        return q

    @property
    def spec_hash(self) -> str:
        """sha256 of the spec file's text."""
        from .cache import sha256_bytes

        return sha256_bytes(self.spec.text.encode())

    @property
    def camera_streams(self) -> tuple[str, ...]:
        """The camera streams ``camera_pose`` knows (always ``"link"``)."""
        return tuple(self._camera_offsets)

    @property
    def urdf_path(self) -> Path:
        """Merged URDF with absolute mesh paths, written to the cache on first use."""
        return self.description.write_urdf(self.cache_dir)

    @property
    def description_hash(self) -> str:
        """sha256 of the canonical merged URDF text (machine independent)."""
        return self.description.description_hash

    # ---------------------------------------------------------------------------- kinematics
    def _as_batch(self, q: np.ndarray) -> tuple[np.ndarray, bool]:
        q = np.asarray(q, dtype=np.float64)
        single = q.ndim == 1
        q2 = q[None] if single else q
        if q2.ndim != 2 or q2.shape[1] != self.n_dof:
            raise ValueError(f"q must be ({self.n_dof},) or (B, {self.n_dof}), got {q.shape}")
        return q2, single

    @cached_property
    def compiled_chain(self) -> CompiledChain:
        """The same kinematics as flat arrays for numba (:mod:`hmpo.robot.compiled_fk`): the
        per-configuration FK of the renderer and the planner."""
        return CompiledChain.of(self)

    def fk(self, q: np.ndarray, upto: str | None = None) -> np.ndarray:
        """Link poses in ``base_link``: q (B, 10) or (10,) -> (B, n_links, 4, 4) float64.

        A single configuration still returns a batch of one, so callers index ``[0]``.
        Joint values are used as given (no clamping to limits). With ``upto`` (a link name)
        only that link and its ancestors are computed, the same values as a full pass; the
        other slots are NaN. The IK iterates on one link's chain: half the links.
        """
        q2, _ = self._as_batch(q)
        B = q2.shape[0]
        fk_pass = self._passes[upto]
        out = np.empty((B, self.n_links, 4, 4))
        out[:, 0] = np.eye(4)
        if len(fk_pass.unset):
            out[:, fk_pass.unset] = np.nan
        cos = np.cos(q2)
        sin = np.sin(q2)
        # Every revolute link's local transform at once (the same elementwise terms, in the
        # same order, as one link at a time).
        qr = fk_pass.revolute_q
        local = (
            fk_pass.m0 + fk_pass.mc * cos[:, qr, None, None] + fk_pass.ms * sin[:, qr, None, None]
        )
        for s, row in zip(fk_pass.steps, fk_pass.local_row, strict=True):
            parent = out[:, s.parent]
            if s.q_index < 0:
                # (B*4, 4) @ (4, 4) is one BLAS call, several times faster than a stacked matmul.
                out[:, s.link] = (parent.reshape(B * 4, 4) @ s.m0).reshape(B, 4, 4)
            elif row < 0:  # prismatic
                np.matmul(parent, s.m0 + s.m1 * q2[:, s.q_index, None, None], out=out[:, s.link])
            else:
                np.matmul(parent, local[:, row], out=out[:, s.link])
        return out

    def link_pose(self, q: np.ndarray, link: str) -> np.ndarray:
        """Pose (B, 4, 4) of one link in ``base_link``."""
        return self.fk(q)[:, self._link_index[link]]

    def camera_pose(self, q: np.ndarray, stream: str = "link") -> np.ndarray:
        """Pose (B, 4, 4) of the dataset camera's OPTICAL frame (z forward, x right, y down).

        The camera is the spec's ``camera.link`` (a link on the robot) or ``camera.mount`` (a
        fixed pose on the root link). ``stream`` picks the origin (``camera.streams``): the
        Fetch's ``"link"`` is ``head_camera_link`` itself, ``"rgb"`` / ``"depth"`` shift it
        0.02 m / 0.045 m along the camera link's +y (to the camera's left, i.e. optical -x) as
        the full Fetch description's rgb/depth frames do. Which origin matches a dataset's
        Kinect is the camera module's call.
        """
        if stream not in self._camera_offsets:
            raise ValueError(
                f"stream must be one of {sorted(self._camera_offsets)}, not {stream!r}"
            )
        return self.link_pose(q, self.camera_link) @ self._camera_offsets[stream]

    def camera_offset(self, stream: str = "link") -> np.ndarray:
        """The optical frame of ``stream`` in ``camera_link``'s frame (4, 4), fixed."""
        return self._camera_offsets[stream]

    def jacobian(
        self,
        q: np.ndarray,
        link: str | None = None,
        joints: str | np.ndarray = "arm",
        point: np.ndarray | None = None,
        poses: np.ndarray | None = None,
    ) -> np.ndarray:
        """Geometric Jacobian (B, 6, n) of ``link`` (rows: linear xyz, angular xyz) in base_link.

        ``link`` defaults to the end effector; ``joints`` is ``"arm"`` (the planning chain),
        ``"all"`` or indices into the joint vector; ``point`` (3,) is an offset in the link
        frame (default the link origin); ``poses`` reuses an ``fk(q)`` result.
        """
        link = self.end_effector if link is None else link
        q2, _ = self._as_batch(q)
        T = self.fk(q2) if poses is None else poses
        if isinstance(joints, str):
            cols = self.arm_joint_indices if joints == "arm" else np.arange(self.n_dof)
        else:
            cols = np.asarray(joints, dtype=np.intp)
        target = T[:, self._link_index[link]]
        p = target[:, :3, 3] if point is None else target[:, :3, :3] @ point + target[:, :3, 3]
        J = np.zeros((T.shape[0], 6, len(cols)))
        ancestors = self._ancestors[link]
        revolute, children = [], []
        for k, qi in enumerate(cols):
            info = self._joint_frames[qi]
            if info[0] not in ancestors:
                continue
            child, axis, prismatic = info[1], info[2], info[3]
            a = T[:, child, :3, :3] @ axis  # the joint axis is fixed in the child frame
            if prismatic:
                J[:, :3, k] = a
            else:
                J[:, 3:, k] = a
                revolute.append(k)
                children.append(child)
        if revolute:
            # Linear part a x (p - joint origin), all revolute joints in one pass.
            axes = np.swapaxes(J[:, 3:, revolute], 1, 2)
            linear = np.empty_like(axes)
            _cross(axes, p[:, None] - T[:, children][:, :, :3, 3], linear)
            J[:, :3, revolute] = np.swapaxes(linear, 1, 2)
        return J

    @cached_property
    def _joint_frames(self) -> tuple[tuple[str, int, np.ndarray, bool], ...]:
        desc = self.description
        out = []
        for name in self.joint_names:
            j = desc.joints[name]
            out.append(
                (
                    name,
                    self._link_index[j.child],
                    j.axis / np.linalg.norm(j.axis),
                    j.type == "prismatic",
                )
            )
        return tuple(out)

    def _chain(self, link: str) -> list[Joint]:
        """The joints from ``link`` up to the root, nearest first."""
        desc = self.description
        joints = []
        cur = link
        while cur != desc.root:
            joints.append(desc.parent_joint[cur])
            cur = joints[-1].parent
        return joints

    @cached_property
    def _passes(self) -> dict[str | None, _Pass]:
        """The FK pass over all links (key None) and, per link, over it and its ancestors."""
        out = {None: _Pass.of(self._steps, np.zeros(0, dtype=np.intp))}
        for link in self.link_names:
            needed = {0} | {self._link_index[j.child] for j in self._chain(link)}
            steps = tuple(s for s in self._steps if s.link in needed)
            unset = np.array(sorted(set(range(self.n_links)) - needed), dtype=np.intp)
            out[link] = _Pass.of(steps, unset)
        return out

    @cached_property
    def _ancestors(self) -> dict[str, frozenset[str]]:
        return {link: frozenset(j.name for j in self._chain(link)) for link in self.link_names}

    def arm_reach(self, link: str | None = None) -> tuple[str, float] | None:
        """(pivot, reach): ``link``'s origin stays within ``reach`` metres of the ``pivot``
        link's origin whatever the arm joints, and only the torso moves the pivot. The pivot
        is the child of the first arm joint above ``link`` (a joint turns its child about the
        child's origin); the reach, the joint offsets below it laid end to end (rotations
        keep lengths). None when no arm joint moves ``link`` or one from the pivot down
        slides. ``link`` defaults to the end effector."""
        chain = self._chain(self.end_effector if link is None else link)
        arm = set(self.chain_joint_names)
        top = max((k for k, j in enumerate(chain) if j.name in arm), default=None)
        if top is None or any(j.type == "prismatic" for j in chain[: top + 1]):
            return None
        return chain[top].child, sum(float(np.linalg.norm(j.origin[:3, 3])) for j in chain[:top])

    # ----------------------------------------------------------------------------- geometry
    @cached_property
    def _boxes(self) -> LinkBoxes:
        from .collision import link_obbs

        return link_obbs(self, self.cache_dir)

    @property
    def box_link_names(self) -> tuple[str, ...]:
        """Links that carry a collision box, in box order."""
        return self._boxes.link_names

    @property
    def box_link_indices(self) -> np.ndarray:
        """Slot in the ``fk`` output of each box's link, shape (L,)."""
        return self._boxes.link_indices

    @property
    def arm_box_mask(self) -> np.ndarray:
        """True for boxes of the spec's planner links (the Fetch's: shoulder_pan onwards,
        gripper and fingers), shape (L,)."""
        return self._boxes.arm_mask

    @property
    def link_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """Oriented bounding boxes of the STL collision meshes: (pose in link (L,4,4), half extents (L,3))."""
        return self._boxes.pose_in_link, self._boxes.half_extents

    def boxes_world(
        self, q: np.ndarray | None = None, poses: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Boxes in base_link: (centers (B,L,3), rotations (B,L,3,3), half_extents (L,3)).

        Pass ``q`` or a precomputed ``poses = fk(q)``.
        """
        if poses is None:
            if q is None:
                raise ValueError("boxes_world needs q or poses")
            poses = self.fk(q)
        b = self._boxes
        world = poses[:, b.link_indices] @ b.pose_in_link
        return world[..., :3, 3], world[..., :3, :3], b.half_extents

    def render_meshes(self, simplified: bool = True) -> tuple[RenderMesh, ...]:
        """Per visual link: :class:`hmpo.robot.meshes.RenderMesh` (link-frame float32 vertices,
        int32 faces, RGB colour), low-poly by default, cached on disk. ``simplified=False``
        gives the full-resolution meshes for a reference renderer."""
        from .meshes import get_render_meshes

        key = bool(simplified)
        cache = self.__dict__.setdefault("_render_cache", {})
        if key not in cache:
            cache[key] = get_render_meshes(self, simplified=key, cache_dir=self.cache_dir).meshes
        return cache[key]

    # ------------------------------------------------------------------------------ pybullet
    def pybullet_joint_indices(self, body_id: int, client: int = 0) -> np.ndarray:
        """pybullet joint index of each entry of the joint vector, shape (10,)."""
        from .bullet import joint_indices

        return joint_indices(self, body_id, client)

    def pybullet_link_indices(self, body_id: int, client: int = 0) -> np.ndarray:
        """pybullet link index (-1 = base) of each entry of ``link_names``."""
        from .bullet import link_indices

        return link_indices(self, body_id, client)


def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """a x b over the last axis (..., 3) into ``out``: the products and differences
    ``np.cross`` takes, in its order (the same bits), without its per-call axis handling,
    which cost the IK more than the arithmetic on its few seeds."""
    np.multiply(a[..., 1], b[..., 2], out=out[..., 0])
    out[..., 0] -= a[..., 2] * b[..., 1]
    np.multiply(a[..., 2], b[..., 0], out=out[..., 1])
    out[..., 1] -= a[..., 0] * b[..., 2]
    np.multiply(a[..., 0], b[..., 1], out=out[..., 2])
    out[..., 2] -= a[..., 1] * b[..., 0]


class FetchRobot(RobotModel):
    """The Fetch (torso, head pan/tilt, 7-DOF arm): the built-in ``fetch`` spec's model.

    The joint vector ``q`` has the 10 moving joints in :data:`JOINT_NAMES` order; poses are in
    the ``base_link`` frame (planar base joints held at zero). ``default_pose`` is torso down,
    head level and the arm in Fetch's standard tucked pose.
    """

    def __init__(
        self,
        description: FetchDescription | None = None,
        cache_dir: str | os.PathLike[str] | None = None,
    ) -> None:
        description = description if description is not None else FetchDescription()
        super().__init__(description.spec, description, cache_dir)


@lru_cache(maxsize=1)
def load_fetch() -> FetchRobot:
    """The process-wide FetchRobot (built once; later calls return the same object)."""
    return FetchRobot()


_LOADED: dict[str, RobotModel] = {}
_LOCK = threading.Lock()


def load_robot(name_or_path: str | os.PathLike[str] = "fetch") -> RobotModel:
    """The process-wide model of a built-in robot (``fetch``, ``pr2``, ``panda``) or of a spec
    file (``path/to/robot.toml``); built once per name or resolved path. ``fetch`` is
    :func:`load_fetch`'s object."""
    key = os.fspath(name_or_path)
    if key == "fetch":
        return load_fetch()
    spec = load_spec(key)
    if spec.folder is not None:
        key = str(Path(key).resolve())
    with _LOCK:
        if key not in _LOADED:
            _LOADED[key] = RobotModel(spec)
        return _LOADED[key]
