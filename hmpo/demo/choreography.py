"""Chain DeepMimic clips into long takes of one person moving about the demo room.

A take alternates *walk* segments, which carry the person towards a random
spot on one of the two stages of :mod:`hmpo.demo.scene`, with *action*
segments (a clip played where the walk stopped). Before each action the
planner picks its stage: mostly (:data:`NEAR_BIAS`) the near one, across the
table from the robot, while near actions fill less than :data:`NEAR_TIME` of
the frames planned so far, and mostly the far one otherwise, so that every
take spends about half its time at the table. Far actions are drawn from all
of :data:`ACTIONS`, near ones from :data:`NEAR_ACTIONS` (punch and kick, the
clips whose hands stay below the top of the colour image at close range),
each from its own shuffled deck.

At the table the person stays put: a near action is played in place (its
clip's travel removed; the lunge of a punch or kick still carries the root
0.3-0.5 m out and back), keeps its root within
:data:`NEAR_SLACK` of the near stage and ends on it, and holds its last pose
while the next segment blends in, so that the blend does not cut its way
back. Of the headings that fit it takes the one that brings the person's
nearest joint closest to the camera on average: the person turns to reach and
kick towards the robot. A near action that follows another is played where
the person stands, without a walk in between (the near stage is too small for
a walk of :data:`MIN_WALK_S`).

Segments start on the output frame grid and overlap their predecessor for a
short blend (0.5 s; 1 s into ``getup_faceup``, whose first pose lies on the
floor), inside which the root-relative pose is interpolated: joint quaternions
slerped, knee/elbow angles and root height lerped, root orientation slerped.
The root's path on the floor is the running sum of the segments' blended
per-frame displacement, so it never jumps and never slides backwards at a
transition. A walk is timed so that it reaches its target at the handover to
the next action, halfway through their blend.

Each segment is placed on the floor by a rotation about the vertical and a
translation. Walks head for their target; a far action keeps its clip's own
travel (kick and punch step forward, dance_a drifts sideways) and tries
headings, preferring to face the camera, and shorter versions of itself; if
nothing fits, it is played on the spot (its root drift removed). A placement
fits when every recorded frame keeps the view rule with a margin
(:data:`VIEW_MARGIN`, :data:`FIT_DEPTH_RANGE`, :data:`FIT_NEAR_DEPTH_RANGE`): a
far action keeps every joint in both Kinect images and 1.6-3.9 m away at
every frame; walks and near actions keep :func:`scene.person_in_view` frame
by frame (the whole body wherever the root stands on or beyond the far
stage's near edge, else the hips and everything above them in both images and
every joint 0.7-3.9 m away). The finished take is checked with
:func:`scene.person_in_view` frame by frame without the margins (1.5-4 m for
the whole body, 0.6-4 m closer) and planned again (with the generator's next
numbers) if a blend strays out of view. Where a blend (or a clip, by a few
centimetres) puts a joint below the floor, the whole body is lifted out for
that frame.

Clip frames are y up; :data:`Y_UP_TO_Z_UP` turns them into the room's z-up
world (clip x forward stays x, clip z to the right becomes world -y).
Frame labels are clip names, taken from the segment with the larger blend
weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hmpo.demo import quat, retarget, scene
from hmpo.demo.mocap import HumanoidFK, MotionClip, Pose, load_clip

Y_UP_TO_Z_UP = quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), math.pi / 2)
LOCOMOTION = "walk"


@dataclass(frozen=True)
class ActionSpec:
    """How an action clip may be played: cycle counts to try (looping clips) and its blend-in."""

    name: str
    cycles: tuple[float, ...] = (1.0,)
    blend_in_s: float = 0.5


# The clips used, with the loopers' cycle counts longest first. Left out:
# backflip, cartwheel and roll (upside down), crawl and getup_facedown (one
# floor clip is enough), run (3.4 m/s crosses the stage in a third of a second).
ACTIONS: tuple[ActionSpec, ...] = (
    ActionSpec("jump", (2.0, 1.0)),
    ActionSpec("kick"),
    ActionSpec("punch"),
    ActionSpec("spin", (1.0, 0.5)),
    ActionSpec("spinkick", (2.0, 1.0)),
    ActionSpec("dance_a", (2.0, 1.0)),
    ActionSpec("dance_b", (2.0, 1.0)),
    ActionSpec("getup_faceup", blend_in_s=1.0),
)
CLIPS: tuple[str, ...] = (LOCOMOTION, *(a.name for a in ACTIONS))
# What is played on the near stage, in place. The others do not fit there: the
# colour image's top edge passes 1.4-1.5 m up at 1 m out, and the dances, jump,
# spin and spinkick raise the hands above it (the head alone, 1.5 m up, keeps the
# root 1.2 m out or more); the get-up lies below the bottom edge.
NEAR_ACTIONS: tuple[str, ...] = ("punch", "kick")
NEAR_TIME = 0.5  # share of a take's frames the planner aims to give to near actions
NEAR_BIAS = 0.85  # chance that the next action goes to the stage that aim asks for
NEAR_SLACK = 0.2  # m a near action's root may stray beyond the near stage's far edge

MIN_WALK_S = 0.8  # every walk lasts at least this, so "walk" is never a flicker
# Placements are checked with a margin, as blending moves the person a little.
VIEW_MARGIN = 0.03  # fraction of the image kept free around the joints
FIT_DEPTH_RANGE = (scene.PERSON_DEPTH_RANGE[0] + 0.1, scene.PERSON_DEPTH_RANGE[1] - 0.1)
FIT_NEAR_DEPTH_RANGE = (scene.NEAR_DEPTH_RANGE[0] + 0.1, scene.NEAR_DEPTH_RANGE[1] - 0.1)
BLEND_S = 0.5


@dataclass(frozen=True)
class Segment:
    """One clip on the take's timeline, placed on the floor."""

    clip: str
    start: int  # first output frame
    length: int  # frames, including the blends at both ends
    blend_in: int  # frames shared with the previous segment
    phase: float  # clip time (s) at the first frame
    yaw: float  # rotation about world z applied to the clip (radians)
    origin: tuple[float, float]  # floor position of the clip's root at ``phase``
    in_place: bool = False  # root drift removed

    @property
    def end(self) -> int:
        return self.start + self.length


@dataclass
class Choreography:
    """A planned take: its segments and the blended world poses and labels per frame."""

    fps: float
    segments: list[Segment]
    pose: Pose  # (T, ...) in the room's world frame
    labels: list[str]
    attempts: int = 1
    notes: dict[str, int] = field(default_factory=dict)


class ClipLibrary:
    """The clips of one process, with forward kinematics for checking placements."""

    def __init__(self, fk: HumanoidFK, fps: float) -> None:
        self.fk = fk
        self.fps = fps
        self._joints: dict[tuple[str, int, bool], np.ndarray] = {}
        self._placed: dict[tuple, tuple[Pose, Pose]] = {}

    def clip(self, name: str) -> MotionClip:
        return load_clip(name)

    def clip_pose(
        self, name: str, phase: float, n: int, in_place: bool = False, frames=None
    ) -> Pose:
        """n poses of a clip at phase + k / fps (k < n, or k in ``frames``), in the clip
        frame (y up).

        ``in_place`` takes away the clip's mean travel on the floor (per cycle,
        for a looping clip), so that it ends about where it started.
        """
        clip = load_clip(name)
        k = np.arange(n) if frames is None else np.asarray(frames)
        t = phase + k / self.fps
        pose = clip.sample(t)
        if in_place:
            ends = clip.sample([0.0, clip.duration]).root_pos
            velocity = (ends[1] - ends[0]) / clip.duration
            velocity[1] = 0.0  # y is up: keep the height
            # A one-shot clip holds its last pose after its end: so does the correction.
            held = t if clip.loop else np.minimum(t, clip.duration)
            root = pose.root_pos - held[:, None] * velocity
            pose = Pose(root, pose.root_quat, pose.spherical, pose.revolute)
        return pose

    def placed_pose(
        self, name: str, phase: float, n: int, in_place: bool, yaw: float
    ) -> tuple[Pose, Pose]:
        """:meth:`clip_pose` and the same turned by :func:`place` (origin 0), remembered:
        planning a take blends the same segments over and over."""
        key = (name, phase, n, in_place, yaw)
        if key not in self._placed:
            if len(self._placed) >= 512:
                self._placed.clear()
            pose = self.clip_pose(name, phase, n, in_place)
            self._placed[key] = pose, place(pose, yaw, (0.0, 0.0))
        return self._placed[key]

    def clip_joints(
        self, name: str, phase: float, n: int, in_place: bool = False, frames=None
    ) -> np.ndarray:
        """(n, 25, 3) Kinect joints of :meth:`clip_pose` in the z-up frame, the first root
        at the origin."""
        key = (name, n, in_place)
        if phase == 0.0 and frames is None and key in self._joints:
            return self._joints[key]
        pose = self.clip_pose(name, phase, n, in_place, frames)
        joints = retarget.kinect_joints(*self.fk.link_frames(place(pose, 0.0, (0.0, 0.0))))
        if phase == 0.0 and frames is None:  # actions start at 0 and recur; walks do not
            self._joints[key] = joints
        return joints


def place(pose: Pose, yaw: float, origin: tuple[float, float]) -> Pose:
    """Clip-frame poses turned z up, rotated by ``yaw`` and moved so the first root is at origin."""
    turn = quat.multiply(quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw), Y_UP_TO_Z_UP)
    root = quat.rotate(turn, pose.root_pos)
    root[:, :2] += np.asarray(origin) - root[0, :2]
    return Pose(root, quat.multiply(turn, pose.root_quat), pose.spherical, pose.revolute)


def _heading(pose: Pose) -> float:
    """World heading of a z-up pose's first root (forward is the root's x axis)."""
    return float(quat.yaw_about_z(pose.root_quat[0]))


def _rotate_xy(points: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) points about z by ``angle`` (K,), giving (K, ..., 3)."""
    c, s = np.cos(angle), np.sin(angle)
    shape = (-1,) + (1,) * (points.ndim - 1)
    c, s = c.reshape(shape), s.reshape(shape)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    return np.stack([c * x - s * y, s * x + c * y, np.broadcast_to(z, (len(angle),) + z.shape)], -1)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _sample_stage_point(
    rng: np.random.Generator, margin: float, stage: str = scene.FAR
) -> np.ndarray:
    x0, x1 = scene.STAGES[stage]
    while True:
        x = rng.uniform(x0 + margin, x1 - margin)
        half = float(scene.stage_half_width(x, margin))
        if half > 0:
            return np.array([x, rng.uniform(-half, half)])


def _blend_frames(seconds: float, fps: float) -> int:
    return max(1, int(math.ceil(seconds * fps - 1e-9)))


class _PlanningFailed(RuntimeError):
    pass


class _Planner:
    def __init__(
        self,
        library: ClipLibrary,
        rng: np.random.Generator,
        n_frames: int,
        actions: tuple[ActionSpec, ...],
        near_time: float = NEAR_TIME,
    ) -> None:
        self.lib = library
        self.rng = rng
        self.fps = library.fps
        self.n_frames = n_frames
        self.actions = {
            scene.FAR: actions,
            scene.NEAR: tuple(a for a in actions if a.name in NEAR_ACTIONS),
        }
        self.near_time = near_time if self.actions[scene.NEAR] else 0.0
        self.blend = _blend_frames(BLEND_S, self.fps)
        walk = library.clip(LOCOMOTION)
        offset = quat.rotate(Y_UP_TO_Z_UP, walk.cycle_offset)
        self.walk_speed = float(np.linalg.norm(offset[:2]) / walk.duration)
        self.walk_direction = math.atan2(offset[1], offset[0])
        self.decks: dict[str, list[ActionSpec]] = {scene.FAR: [], scene.NEAR: []}
        self.in_place = 0
        self.near = 0
        self.near_frames = 0  # frames of the near actions planned so far

    def draw_stage(self, planned: int) -> str:
        """The stage of the next action, ``planned`` frames into the take.

        Mostly the near one while near actions filled less than ``near_time`` of the
        frames so far (at the start: with that chance), mostly the far one otherwise.
        """
        if self.near_time <= 0.0:
            return scene.FAR
        if planned:
            want = self.near_frames < self.near_time * planned
        else:
            want = bool(self.rng.uniform() < self.near_time)
        p = NEAR_BIAS if want else 1.0 - NEAR_BIAS
        return scene.NEAR if self.rng.uniform() < p else scene.FAR

    def draw_action(self, stage: str) -> ActionSpec:
        deck, actions = self.decks[stage], self.actions[stage]
        if not deck:
            deck.extend(actions[i] for i in self.rng.permutation(len(actions)))
        return deck.pop()

    def fits(
        self, joints: np.ndarray, yaws: np.ndarray, origin: np.ndarray, stage: str | None = None
    ) -> np.ndarray:
        """Which yaws keep the view rule; joints are root-relative z-up (n, 25, 3).

        A far action (``stage`` FAR) keeps every joint in view at every frame; any
        other segment keeps :func:`scene.person_in_view` frame by frame, by where its
        root is. A near action keeps its root within :data:`NEAR_SLACK` of the near
        stage's far edge, the person staying at the table, and ends on the stage.
        """
        world = _rotate_xy(joints, yaws)
        world[..., :2] += origin
        ok = scene.person_in_view(
            world,
            VIEW_MARGIN,
            FIT_DEPTH_RANGE,
            FIT_NEAR_DEPTH_RANGE,
            True if stage == scene.FAR else None,
        )
        ok = ok.reshape(len(yaws), -1).all(axis=1)
        if stage == scene.NEAR:
            root = world[..., scene.ROOT_JOINT, :2]
            ok &= (root[..., 0] <= scene.NEAR_STAGE_X[1] + NEAR_SLACK).all(axis=1)
            # and ends where a walk or the next action can start
            ok &= scene.inside_stage(root[:, -1], 0.0, scene.NEAR)
        return ok

    def walk_segment(
        self, start: int, blend_in: int, origin: np.ndarray, target: np.ndarray, tail: int
    ) -> Segment | None:
        """A walk from ``origin`` that hands over to the next action at ``target``.

        The walk leads the blended motion from the middle of its blend-in to the
        handover, the middle of its ``tail`` (the action's blend-in): it is timed to
        cover the distance in that stretch, and that stretch is what is checked.
        """
        distance = float(np.linalg.norm(target - origin))
        lead, lag = blend_in // 2, tail // 2
        walking = round(distance / self.walk_speed * self.fps)
        moving = max(round(MIN_WALK_S * self.fps), walking - (blend_in - lead) - lag)
        length = blend_in + moving + tail
        handover = blend_in + moving + lag
        phase = float(self.rng.uniform(0.0, self.lib.clip(LOCOMOTION).duration))
        heading = math.atan2(target[1] - origin[1], target[0] - origin[0])
        yaw = heading - self.walk_direction
        # The arrival fails most often (the head above the image top close up): check it
        # alone before the whole stretch.
        for frames in ([lead, handover], np.arange(lead, handover + 1)):
            joints = self.lib.clip_joints(LOCOMOTION, phase, 0, frames=frames)
            joints[..., :2] -= joints[0, 0, :2]
            if not self.fits(joints, np.array([yaw]), origin)[0]:
                return None
        return Segment(LOCOMOTION, start, length, blend_in, phase, yaw, tuple(origin))

    def action_segment(
        self, spec: ActionSpec, start: int, blend_in: int, origin: np.ndarray, stage: str
    ) -> Segment | None:
        clip = self.lib.clip(spec.name)
        # Prefer facing the camera (at the world origin), within about +-90 degrees.
        to_camera = math.atan2(-origin[1], -origin[0])
        offsets = np.radians(np.arange(-180, 180, 15))
        order = np.argsort(np.abs(offsets) + self.rng.uniform(0, math.radians(75), len(offsets)))
        cycles = spec.cycles if clip.loop else (1.0,)
        near = stage == scene.NEAR
        # At the table the person stays put: in place, holding a one-shot clip's last
        # pose while the next segment blends in (the blend would cut its way back).
        hold = self.blend if near and not clip.loop else 0
        for in_place in (True,) if near else (False, True):
            for n_cycles in cycles:
                length = round(n_cycles * clip.duration * self.fps) + 1 + hold
                joints = self.lib.clip_joints(spec.name, 0.0, length, in_place)
                own = _heading(place(self.lib.clip_pose(spec.name, 0.0, 1), 0.0, (0.0, 0.0)))
                yaws = to_camera + offsets[order] - own
                ok = self.fits(joints, yaws, origin, stage)
                if ok.any():
                    self.in_place += in_place and not near  # a far action that did not fit
                    self.near += near
                    best = np.argmax(ok)
                    if near:
                        # Turned towards the robot: the heading that brings the
                        # person's nearest joint closest to the camera on average.
                        best = np.flatnonzero(ok)[np.argmin(self._reach(joints, yaws[ok], origin))]
                    yaw = float(yaws[best])
                    return Segment(
                        spec.name, start, length, blend_in, 0.0, yaw, tuple(origin), in_place
                    )
        return None

    @staticmethod
    def _reach(joints: np.ndarray, yaws: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """(K,) mean over frames of the nearest joint's distance to the colour camera."""
        world = _rotate_xy(joints, yaws)
        world[..., :2] += origin
        distance = np.linalg.norm(scene.to_colour_optical(world), axis=-1)
        return distance.min(axis=-1).mean(axis=-1)

    def _where(self, segments: list[Segment], frame: int) -> np.ndarray:
        """The blended root's floor position at ``frame``."""
        # Blending moves the root a little off the placed clips: carry on from where
        # the blended path really is, or the error would add up.
        return root_path(self.lib, segments, frame + 1)[frame]

    def plan(self) -> list[Segment]:
        segments: list[Segment] = []
        here = self.draw_stage(0)  # the stage the person stands on
        position = _sample_stage_point(self.rng, 0.2, here)
        start, blend_in = 0, 0
        failures = 0
        while start + blend_in < self.n_frames:
            if failures > 50:
                raise _PlanningFailed(f"cannot place any action after frame {start}")
            stage = self.draw_stage(start)
            spec = self.draw_action(stage)
            action_blend = _blend_frames(spec.blend_in_s, self.fps)
            if stage == here == scene.NEAR:
                # At the table: turn from one task to the next where the person stands.
                action = self.action_segment(spec, start, blend_in, position, stage)
                if action is None:  # the near stage is too small to walk about on
                    failures += 1
                    continue
                segments.append(action)
                start, blend_in = action.end - self.blend, self.blend
                position = self._where(segments, start)
                self.near_frames += action.length - self.blend
                continue
            for _ in range(40):
                target = _sample_stage_point(self.rng, 0.1, stage)
                if np.linalg.norm(target - position) < MIN_WALK_S * self.walk_speed:
                    continue
                walk = self.walk_segment(start, blend_in, position, target, action_blend)
                if walk is None:
                    continue
                # The action takes over halfway through the blend: start it there.
                handover = walk.end - action_blend + action_blend // 2
                action_origin = self._where([*segments, walk], handover)
                action = self.action_segment(
                    spec, walk.end - action_blend, action_blend, action_origin, stage
                )
                if action is None:
                    continue
                segments += [walk, action]
                start = action.end - self.blend
                blend_in = self.blend
                position = self._where(segments, start)
                if stage == scene.NEAR:
                    self.near_frames += action.length - self.blend
                here = stage
                break
            else:
                failures += 1
        return segments


def _weights(seg: Segment, n: int) -> np.ndarray:
    """The blend weight of ``seg`` in its first ``n`` frames: rising over its blend-in."""
    k = np.arange(n)
    w = _smoothstep((k + 1) / (seg.blend_in + 1)) if seg.blend_in else np.ones(n)
    return np.where(k < seg.blend_in, w, 1.0)


def root_path(library: ClipLibrary, segments: list[Segment], n_frames: int) -> np.ndarray:
    """(n_frames, 2) floor path of the root of the blended segments (as :func:`blend`)."""
    root_xy = np.zeros((n_frames, 2))
    weight_out = np.zeros(n_frames)
    step = np.zeros((n_frames, 2))
    for i, seg in enumerate(segments):
        lo, hi = seg.start, min(seg.end, n_frames)
        if lo >= n_frames:
            break
        n = hi - lo
        _, placed = library.placed_pose(
            seg.clip, seg.phase - 1.0 / library.fps, n + 1, seg.in_place, seg.yaw
        )
        if i == 0:
            root_xy[0] = np.asarray(seg.origin)
        w = _weights(seg, n)
        idx = slice(lo, hi)
        old = weight_out[idx] > 0
        disp = np.diff(placed.root_pos[:, :2], axis=0)
        step[idx] = np.where(old[:, None], step[idx] * (1 - w[:, None]), 0.0) + w[:, None] * disp
        weight_out[idx] = 1.0
    root_xy[1:] = root_xy[0] + np.cumsum(step[1:], axis=0)
    return root_xy


def blend(library: ClipLibrary, segments: list[Segment], n_frames: int) -> tuple[Pose, list[str]]:
    """World poses and labels of frames 0..n_frames-1 from placed, overlapping segments."""
    fps = library.fps
    root_z = np.zeros(n_frames)
    root_quat = np.zeros((n_frames, 4))
    spherical = np.zeros((n_frames, 8, 4))
    revolute = np.zeros((n_frames, 4))
    weight_out = np.zeros(n_frames)  # weight already given to the earlier of two segments
    labels: list[str | None] = [None] * n_frames
    for seg in segments:
        lo, hi = seg.start, min(seg.end, n_frames)
        if lo >= n_frames:
            break
        n = hi - lo
        # One extra pose before the first frame gives every frame a displacement.
        pose, placed = library.placed_pose(
            seg.clip, seg.phase - 1.0 / fps, n + 1, seg.in_place, seg.yaw
        )
        w = _weights(seg, n)
        idx = slice(lo, hi)
        old = weight_out[idx] > 0
        prev_root_quat, prev_spherical = root_quat[idx].copy(), spherical[idx].copy()
        root_z[idx] = np.where(old, root_z[idx] * (1 - w), 0.0) + w * placed.root_pos[1:, 2]
        root_quat[idx] = placed.root_quat[1:]
        spherical[idx] = pose.spherical[1:]
        if old.any():
            o = lo + np.flatnonzero(old)
            root_quat[o] = quat.slerp(prev_root_quat[o - lo], placed.root_quat[1:][old], w[old])
            spherical[o] = quat.slerp(
                prev_spherical[o - lo], pose.spherical[1:][old], w[old][:, None]
            )
        revolute[idx] = np.where(old[:, None], revolute[idx] * (1 - w[:, None]), 0.0) + (
            w[:, None] * pose.revolute[1:]
        )
        for i in range(n):
            if not old[i] or w[i] >= 0.5:
                labels[lo + i] = seg.clip
        weight_out[idx] = 1.0
    if any(label is None for label in labels):
        raise ValueError(f"segments do not cover all {n_frames} frames")
    root_xy = root_path(library, segments, n_frames)
    root = np.concatenate([root_xy, root_z[:, None]], axis=1)
    return Pose(root, root_quat, spherical, revolute), labels  # type: ignore[arg-type]


def plan_take(
    library: ClipLibrary,
    rng: np.random.Generator,
    n_frames: int,
    actions: tuple[ActionSpec, ...] = ACTIONS,
    max_attempts: int = 20,
    near_time: float = NEAR_TIME,
) -> Choreography:
    """Plan a take of ``n_frames`` frames at ``library.fps`` that keeps the view rule throughout.

    ``near_time`` is the share of frames the planner aims to give to actions on
    the near stage (0: the far stage only).
    """
    for attempt in range(1, max_attempts + 1):
        planner = _Planner(library, rng, n_frames, actions, near_time)
        try:
            segments = planner.plan()
        except _PlanningFailed:
            continue
        pose, labels = blend(library, segments, n_frames)
        joints = retarget.kinect_joints(*library.fk.link_frames(pose))
        # Lowering the root into a floor clip faster than the legs fold, a blend can
        # push a foot through the floor (so can a few clip frames, by centimetres):
        # lift the whole body out. A root shift moves every joint alike.
        lift = np.maximum(0.0, -joints[..., 2].min(axis=1))
        root = pose.root_pos.copy()
        root[:, 2] += lift
        pose = Pose(root, pose.root_quat, pose.spherical, pose.revolute)
        joints[..., 2] += lift[:, None]
        if scene.person_in_view(joints).all():
            return Choreography(
                library.fps,
                segments,
                pose,
                labels,
                attempts=attempt,
                notes={"in_place_actions": planner.in_place, "near_actions": planner.near},
            )
    raise RuntimeError(f"no take of {n_frames} frames stayed in view in {max_attempts} attempts")
