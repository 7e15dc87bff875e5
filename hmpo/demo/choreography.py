"""Takes of one person going about the demo room: walks between places and activities at them.

A take alternates *walks* (DeepMimic's captured walk, played at 1.05-1.15x
its speed: 1.03-1.13 m/s) with *activities* at the room's places
(:data:`hmpo.demo.scene.PLACES`) or on a free spot of a stage, scripted by
:mod:`hmpo.demo.activities`: take an item from the shelf, carry it to the
table across from the robot and put it down, work at the table, take it back
and return it to the shelf, open and close the cabinet, sit down on the chair
and stand up, pick something up from the floor, wave or point at the robot.
What comes next follows from where the item is (one item per take: on the
shelf, in the hand, on the table) and from a near-time aim: the next
activity goes mostly (:data:`NEAR_BIAS`) to the near stage while activities
there have filled less than :data:`NEAR_TIME` of the frames planned so far,
and mostly to the far stage otherwise, so that every take spends about that
share of its time across the table from the robot, within the Fetch arm's
reach. Each stage draws its activities from its own shuffled deck, so a take
covers most of them.

Segments start on the output frame grid and overlap their predecessor for a
short blend (0.5 s, 1 s where the person turns by more than 90 degrees),
inside which the root-relative pose is interpolated: joint quaternions
slerped, knee/elbow angles and root height lerped, root orientation slerped.
The root's path on the floor is the running sum of the segments' blended
per-frame displacement, so it never jumps: a walk's blend into the next
activity is the person slowing to a stop, its blend out of the last one the
start. A walk is timed so that it reaches its target at the handover to the
next activity, halfway through their blend. While the item is in the hand
the walk is a *carry*: the right arm holds it in front of the chest instead
of swinging.

Placements keep the view rule of :func:`scene.person_in_view` frame by frame
with a margin (:data:`VIEW_MARGIN`, :data:`FIT_DEPTH_RANGE`,
:data:`FIT_NEAR_DEPTH_RANGE`), and walks keep out of the chair
(:func:`scene.clear_of_seats`). The finished take is checked again without
the margins and planned anew (with the generator's next numbers) if a blend
strays out of view. Where a blend puts a joint below the floor, the whole
body is lifted out for that frame.

Clip frames are y up; :data:`Y_UP_TO_Z_UP` turns them into the room's z-up
world (clip x forward stays x, clip z to the right becomes world -y). Frame
labels are the activities' own (:data:`hmpo.demo.activities.LABELS`), taken
from the segment with the larger blend weight. The item's world position per
frame follows the right hand from the frame it is grasped to the frame it is
let go, and rests where it was put otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hmpo.demo import activities, body, quat, retarget, scene
from hmpo.demo.activities import CARRY, LABELS, WALK, Activity
from hmpo.demo.mocap import (
    LINK,
    REVOLUTE_JOINTS,
    SPHERICAL_JOINTS,
    HumanoidFK,
    MotionClip,
    Pose,
    load_clip,
)

Y_UP_TO_Z_UP = quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), math.pi / 2)
LOCOMOTION = "walk"
CLIPS: tuple[str, ...] = LABELS  # the class names a demo dataset lists

NEAR_TIME = 0.5  # share of a take's frames the planner aims to give to near activities
NEAR_BIAS = 0.85  # chance that the next activity goes to the stage that aim asks for
WALK_RATE = (1.05, 1.15)  # playback rate of the walk clip (0.98 m/s at 1.0)
MIN_WALK_S = 0.8  # every walk lasts at least this, so "walk" is never a flicker
MIN_WALK_RATE = 0.5  # a short way is walked slower, down to this rate; shorter ones not at all
TAKE_CHANCE = 0.25  # chance that the item is taken (or put down) where it can be
STAGE_HYSTERESIS_S = 8.0  # s of near time the aim may be off before the stage changes
STOP_DISTANCE = (0.5, 1.1)  # m from where the person stands to a pause spot
FREE_DISTANCE = (0.5, 1.6)  # m from there to where a wave or a pick-up happens
STAY_RADIUS = 0.35  # m: a place this close to where the person stands needs no walk
ARRIVAL_TOLERANCE = 0.15  # m an activity may start off its place (blending moves it)
# Placements are checked with a margin, as blending moves the person a little.
VIEW_MARGIN = 0.03  # fraction of the image kept free around the joints
FIT_DEPTH_RANGE = (scene.PERSON_DEPTH_RANGE[0] + 0.1, scene.PERSON_DEPTH_RANGE[1] - 0.1)
FIT_NEAR_DEPTH_RANGE = (scene.NEAR_DEPTH_RANGE[0] + 0.1, scene.NEAR_DEPTH_RANGE[1] - 0.1)
BLEND_S, TURN_BLEND_S = 0.5, 1.0
ITEM_OFFSET = np.array([0.0, -0.09, 0.0])  # the item's centre in the right wrist link frame
GRIP_HEIGHT = 0.2  # m above a surface where the wrist takes the item (a book) standing on it
CAMERA_WORLD = np.array([0.0, 0.0, scene.CAMERA_HEIGHT])

# What each stage offers; the item activities only where the item is.
# A "stop" is a pause on a walk, at a free spot: part of the walk (its label).
NEAR_ACTIVITIES = ("work-at-table", "point", "take-table", "put-table", "stop", "stop")
FAR_ACTIVITIES = (
    "cabinet", "sit", "wave", "pick-up", "take-shelf", "put-shelf", "stop", "stop", "stop",
)  # fmt: skip


@dataclass(frozen=True)
class Segment:
    """One clip on the take's timeline, placed on the floor."""

    clip: str  # "walk" or the library name of a scripted activity
    start: int  # first output frame
    length: int  # frames, including the blends at both ends
    blend_in: int  # frames shared with the previous segment
    phase: float  # clip time (s) at the first frame
    yaw: float  # rotation about world z applied to the clip (radians)
    origin: tuple[float, float]  # floor position of the clip's root at ``phase``
    rate: float = 1.0  # clip seconds per second
    carry: bool = False  # a walk with the item in the right hand

    @property
    def end(self) -> int:
        return self.start + self.length


@dataclass
class Choreography:
    """A planned take: its segments, the blended world poses, labels and the item per frame."""

    fps: float
    segments: list[Segment]
    pose: Pose  # (T, ...) in the room's world frame
    labels: list[str]
    item: np.ndarray  # (T, 3) world centre of the item
    holding: np.ndarray  # (T,) bool, the item in the right hand
    attempts: int = 1
    notes: dict[str, int] = field(default_factory=dict)


def _carry_arm() -> tuple[np.ndarray, float]:
    """The right shoulder quaternion and elbow angle holding the item in front of the chest."""
    start = activities.standing()
    start["right"] = activities.HOLD_RIGHT
    posture = activities.Script(start, CARRY).sample(np.zeros(1))
    held = body.pose(posture)
    return held.spherical[0, _RIGHT_SHOULDER], float(held.revolute[0, _RIGHT_ELBOW])


_RIGHT_SHOULDER = SPHERICAL_JOINTS.index("right_shoulder")
_RIGHT_ELBOW = REVOLUTE_JOINTS.index("right_elbow")
_CARRY_ARM = _carry_arm()


class ClipLibrary:
    """The clips of one process, the scripted activities of the take being planned, and
    forward kinematics for checking placements."""

    def __init__(self, fk: HumanoidFK, fps: float) -> None:
        self.fk = fk
        self.fps = fps
        self._activities: dict[str, Activity] = {}
        self._placed: dict[tuple, tuple[Pose, Pose]] = {}
        self._count = 0

    def register(self, activity: Activity) -> str:
        """Keep a scripted activity for this take; returns its library name."""
        self._count += 1
        name = f"{activity.name}#{self._count}"
        self._activities[name] = activity
        return name

    def activity(self, name: str) -> Activity | None:
        return self._activities.get(name)

    def forget(self) -> None:
        """Drop the scripted activities (a new take begins)."""
        self._activities.clear()
        self._placed.clear()

    def clip(self, name: str) -> MotionClip:
        activity = self._activities.get(name)
        return activity.clip if activity is not None else load_clip(name)

    def clip_pose(
        self,
        name: str,
        phase: float,
        n: int,
        frames=None,
        rate: float = 1.0,
        carry: bool = False,
    ) -> Pose:
        """n poses of a clip at phase + rate k / fps (k < n, or k in ``frames``), in the
        clip frame (y up).

        ``carry`` holds the right arm as it carries the item.
        """
        clip = self.clip(name)
        k = np.arange(n) if frames is None else np.asarray(frames)
        t = phase + rate * k / self.fps
        pose = clip.sample(t)
        if carry:
            spherical, revolute = pose.spherical.copy(), pose.revolute.copy()
            spherical[:, _RIGHT_SHOULDER] = _CARRY_ARM[0]
            revolute[:, _RIGHT_ELBOW] = _CARRY_ARM[1]
            pose = Pose(pose.root_pos, pose.root_quat, spherical, revolute)
        return pose

    def segment_pose(self, seg: Segment, n: int) -> tuple[Pose, Pose]:
        """n + 1 poses of ``seg`` from one frame before its start: in the clip frame and
        turned by its yaw (origin 0), remembered: planning blends the same segments over
        and over."""
        key = (seg.clip, seg.phase, n, seg.yaw, seg.rate, seg.carry)
        if key not in self._placed:
            if len(self._placed) >= 512:
                self._placed.clear()
            pose = self.clip_pose(
                seg.clip, seg.phase - seg.rate / self.fps, n + 1, rate=seg.rate, carry=seg.carry
            )
            self._placed[key] = pose, place(pose, seg.yaw, (0.0, 0.0))
        return self._placed[key]

    def pose_joints(self, pose: Pose) -> np.ndarray:
        """(n, 25, 3) Kinect joints of n clip-frame poses (:meth:`clip_pose`) in the z-up
        frame, the first root at the origin."""
        return retarget.kinect_joints(*self.fk.link_frames(place(pose, 0.0, (0.0, 0.0))))

    def labels(self, seg: Segment, k: np.ndarray) -> list[str]:
        """Labels of ``seg`` at its frames ``k`` (0 = its first)."""
        activity = self._activities.get(seg.clip)
        if activity is None:  # a captured clip: the walk, or another clip by its own name
            label = (CARRY if seg.carry else WALK) if seg.clip == LOCOMOTION else seg.clip
            return [label] * len(k)
        return activity.label_at(seg.phase + seg.rate * np.asarray(k) / self.fps)


def place(pose: Pose, yaw: float, origin: tuple[float, float]) -> Pose:
    """Clip-frame poses turned z up, rotated by ``yaw`` and moved so the first root is at origin."""
    turn = quat.multiply(quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw), Y_UP_TO_Z_UP)
    root = quat.rotate(turn, pose.root_pos)
    root[:, :2] += np.asarray(origin) - root[0, :2]
    return Pose(root, quat.multiply(turn, pose.root_quat), pose.spherical, pose.revolute)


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


def to_local(points_world: np.ndarray, origin: np.ndarray, yaw: float) -> np.ndarray:
    """World points (..., 3) in the clip frame of a person at ``origin`` facing ``yaw``."""
    p = np.asarray(points_world, dtype=np.float64)
    dx, dy = p[..., 0] - origin[0], p[..., 1] - origin[1]
    c, s = math.cos(yaw), math.sin(yaw)
    forward, left = c * dx + s * dy, -s * dx + c * dy
    return np.stack([forward, p[..., 2], -left], axis=-1)


class _PlanningFailed(RuntimeError):
    pass


@dataclass
class _Stop:
    """Where the next activity happens and how the person faces there."""

    kind: str
    stage: str
    target: np.ndarray  # floor point to stand on
    yaw: float


class _Planner:
    def __init__(
        self, library: ClipLibrary, rng: np.random.Generator, n_frames: int, near_time: float
    ) -> None:
        self.lib = library
        self.rng = rng
        self.fps = library.fps
        self.n_frames = n_frames
        self.near_time = near_time
        self.blend = _blend_frames(BLEND_S, self.fps)
        walk = library.clip(LOCOMOTION)
        offset = quat.rotate(Y_UP_TO_Z_UP, walk.cycle_offset)
        self.walk_speed = float(np.linalg.norm(offset[:2]) / walk.duration)
        self.walk_direction = math.atan2(offset[1], offset[0])
        self.decks: dict[str, list[str]] = {scene.FAR: [], scene.NEAR: []}
        self.near_frames = 0  # frames of the near activities planned so far
        self.holding = False
        self.item_at = "shelf" if rng.uniform() < 0.6 else "table"
        # Where the hand goes to take the item (world): where it was last put down.
        self.item_world = self._item_spot(self.item_at)
        self.counts: dict[str, int] = {}
        self.position: np.ndarray | None = None  # where the person stands between segments
        self.last = ""  # the kind of the last activity
        self.stage = scene.FAR  # the stage of the last activity

    # -- what comes next
    def draw_stage(self, planned: int) -> str:
        """The stage of the next activity, ``planned`` frames into the take (module docs).

        The aim has a hysteresis of :data:`STAGE_HYSTERESIS_S`: the person stays on
        the stage they are on until the near share is that far off its aim, so that
        they do a few things at a place before walking across the room.
        """
        if self.near_time <= 0.0:
            return scene.FAR
        if not planned:
            want = bool(self.rng.uniform() < self.near_time)
        else:
            slack = STAGE_HYSTERESIS_S * self.fps * (1.0 if self.stage == scene.NEAR else -1.0)
            want = self.near_frames < self.near_time * planned + slack
        p = NEAR_BIAS if want else 1.0 - NEAR_BIAS
        self.stage = scene.NEAR if self.rng.uniform() < p else scene.FAR
        return self.stage

    def allowed(self, kind: str) -> bool:
        if kind.startswith("put-"):
            # Not straight back where it was just taken from: it is carried somewhere.
            return self.holding and self.last != "take-" + kind.removeprefix("put-")
        if self.holding:
            return kind == "stop"  # the item is put down first
        if kind.startswith("take-"):
            # Not straight back from where it was just put down.
            return self.item_at == kind.removeprefix("take-") and self.last != "put-" + self.item_at
        return True

    def draw_kind(self, stage: str) -> str | None:
        if self.holding and self.near_time <= 0.0:
            return "put-shelf"
        kinds = NEAR_ACTIVITIES if stage == scene.NEAR else FAR_ACTIVITIES
        wanted = [k for k in kinds if self.allowed(k)]
        if not wanted:
            return None
        # Where the item can be taken or put down, it is (with TAKE_CHANCE): it gets about.
        takes = [k for k in wanted if k.startswith(("take-", "put-"))]
        if takes and self.rng.uniform() < TAKE_CHANCE:
            return takes[0]
        deck = self.decks[stage]
        if not any(k in wanted for k in deck):
            deck[:] = [kinds[i] for i in self.rng.permutation(len(kinds))]
        for i in range(len(deck) - 1, -1, -1):
            if deck[i] in wanted:
                return deck.pop(i)
        return None

    def stop(self, kind: str, stage: str) -> _Stop:
        rng = self.rng
        if kind in ("take-shelf", "put-shelf"):
            p = scene.PLACES["shelf"]
            jitter = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.1, 0.1)])
            return _Stop(kind, stage, np.asarray(p.stand) + jitter, p.facing + rng.normal(0, 0.1))
        if kind == "stop":
            # A few steps on: people pause on short walks more than on long ones.
            target = self._spot_nearby(stage, STOP_DISTANCE)
            return _Stop(kind, stage, target, rng.uniform(-math.pi, math.pi))
        if kind in ("take-table", "put-table", "work-at-table") or (
            kind == "point" and stage == scene.NEAR
        ):
            p = scene.PLACES["table"]
            jitter = np.array([rng.uniform(-0.03, 0.08), rng.uniform(-0.2, 0.2)])
            target = np.asarray(p.stand) + jitter
            to_camera = math.atan2(-target[1], -target[0])
            return _Stop(kind, scene.NEAR, target, to_camera + rng.normal(0, 0.1))
        if kind in ("cabinet", "sit"):
            p = scene.PLACES["cabinet" if kind == "cabinet" else "chair"]
            jitter = np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03)])
            return _Stop(kind, stage, np.asarray(p.stand) + jitter, p.facing)
        # Free activities on a spot of the far stage, facing the robot more or less.
        target = self._spot_nearby(scene.FAR, FREE_DISTANCE)
        to_camera = math.atan2(-target[1], -target[0])
        spread = 0.3 if kind in ("wave", "point") else 1.0
        return _Stop(kind, scene.FAR, target, to_camera + rng.uniform(-spread, spread))

    def _spot_nearby(self, stage: str, distance: tuple[float, float]) -> np.ndarray:
        """A free spot of ``stage``, ``distance`` (m) from where the person stands when one
        of 20 draws is (the last draw otherwise)."""
        margin = 0.05 if stage == scene.NEAR else 0.25
        for _ in range(20):
            target = _sample_stage_point(self.rng, margin, stage)
            if self.position is None:
                break
            if distance[0] <= np.linalg.norm(target - self.position) <= distance[1]:
                break
        return target

    def script(self, stop: _Stop, origin: np.ndarray) -> Activity:
        """The activity of ``stop`` performed from ``origin`` (where the walk really ended)."""
        rng, kind, yaw = self.rng, stop.kind, stop.yaw

        def local(point) -> np.ndarray:
            return to_local(np.asarray(point, dtype=np.float64), origin, yaw)

        camera = local(CAMERA_WORLD)
        if kind.startswith("take-"):
            lean = 0.4 if kind == "take-table" else 0.2
            return activities.take_item(rng, local(self.item_world), lean=lean)
        if kind.startswith("put-"):
            where = kind.removeprefix("put-")
            self.item_world = self._item_spot(where, origin)
            label = "put-down-item" if where == "table" else "put-back-item"
            lean = 0.4 if where == "table" else 0.2
            return activities.put_item(rng, local(self.item_world), label, lean=lean)
        if kind == "work-at-table":
            table = local((scene.TABLE_X + 0.16, origin[1], scene.TABLE_HEIGHT))
            return activities.work_at_table(rng, float(table[0]), scene.TABLE_HEIGHT)
        if kind == "cabinet":
            front = origin[1] - (scene.CABINET_XY[1] + 0.22) - 0.02
            return activities.cabinet(rng, float(front), scene.CABINET_HANDLE_Z)
        if kind == "sit":
            return activities.sit(rng, camera)
        if kind == "stop":
            return activities.stop(rng, camera, CARRY if self.holding else WALK)
        if kind == "pick-up":
            return activities.pick_up(rng, camera)
        if kind == "wave":
            return activities.wave(rng, camera)
        return activities.point(rng, camera)

    def _item_spot(self, where: str, origin: np.ndarray | None = None) -> np.ndarray:
        """A world point for the hand holding the item over a shelf board or the table top
        (in front of ``origin`` on the table)."""
        rng = self.rng
        if where == "shelf":
            board = scene.SHELF_BOARDS[int(rng.integers(2, 4))]
            return np.array([scene.SHELF_X + 0.03, scene.SHELF_Y + rng.uniform(-0.05, 0.3),
                             board + GRIP_HEIGHT])  # fmt: skip
        y = (0.0 if origin is None else origin[1]) + rng.uniform(-0.15, 0.15)
        return np.array([scene.TABLE_X + 0.14, y, scene.TABLE_HEIGHT + GRIP_HEIGHT])

    # -- checks
    def fits(self, joints: np.ndarray, yaw: float, origin: np.ndarray, walk: bool) -> bool:
        """Whether root-relative z-up joints (n, 25, 3) turned by ``yaw`` and moved to
        ``origin`` keep the view rule with its margins (walks: and keep out of the chair)."""
        world = _rotate_xy(joints, np.array([yaw]))[0]
        world[..., :2] += origin
        ok = scene.person_in_view(world, VIEW_MARGIN, FIT_DEPTH_RANGE, FIT_NEAR_DEPTH_RANGE)
        if walk:
            ok &= scene.clear_of_seats(world).all(axis=-1)
        return bool(ok.all())

    def walk_segment(
        self, start: int, blend_in: int, origin: np.ndarray, target: np.ndarray, tail: int
    ) -> Segment | None:
        """A walk from ``origin`` that hands over to the next activity at ``target``.

        The walk leads the blended motion from the middle of its blend-in to the
        handover, the middle of its ``tail`` (the activity's blend-in): it is timed
        to cover the distance in that stretch, and that stretch is what is checked.
        """
        rate = float(self.rng.uniform(*WALK_RATE))
        distance = float(np.linalg.norm(target - origin))
        lead, lag = blend_in // 2, tail // 2
        walking = round(distance / (self.walk_speed * rate) * self.fps)
        moving = max(round(MIN_WALK_S * self.fps), walking - (blend_in - lead) - lag)
        if moving > walking - (blend_in - lead) - lag:
            # Too short a way for a walk of MIN_WALK_S at full pace: shorter, slower steps.
            rate *= walking / (moving + (blend_in - lead) + lag)
            if rate < MIN_WALK_RATE:
                return None
        length = blend_in + moving + tail
        handover = blend_in + moving + lag
        phase = float(self.rng.uniform(0.0, self.lib.clip(LOCOMOTION).duration))
        heading = math.atan2(target[1] - origin[1], target[0] - origin[0])
        yaw = heading - self.walk_direction
        frames = np.arange(lead, handover + 1)
        walk = self.lib.clip_pose(LOCOMOTION, phase, 0, frames, rate, carry=self.holding)
        joints = self.lib.pose_joints(walk)
        joints[..., :2] -= joints[0, 0, :2]
        if not self.fits(joints, yaw, origin, walk=True):
            return None
        return Segment(LOCOMOTION, start, length, blend_in, phase, yaw, tuple(origin),
                       rate=rate, carry=self.holding)  # fmt: skip

    def activity_segment(
        self, stop: _Stop, start: int, blend_in: int, origin: np.ndarray
    ) -> Segment | None:
        if np.linalg.norm(origin - stop.target) > ARRIVAL_TOLERANCE:
            return None  # the walk did not bring the person to the place
        activity = self.script(stop, origin)
        name = self.lib.register(activity)
        length = int(math.floor(activity.clip.duration * self.fps)) + 1
        joints = self.lib.pose_joints(self.lib.clip_pose(name, 0.0, length))
        if not self.fits(joints, stop.yaw, origin, walk=False):
            return None
        return Segment(name, start, length, blend_in, 0.0, stop.yaw, tuple(origin))

    def _where(self, segments: list[Segment], frame: int) -> np.ndarray:
        """The blended root's floor position at ``frame``."""
        # Blending moves the root a little off the placed clips: carry on from where
        # the blended path really is, or the error would add up.
        return root_path(self.lib, segments, frame + 1)[frame]

    def _turn_blend(self, from_yaw: float, to_yaw: float) -> int:
        turn = abs((to_yaw - from_yaw + math.pi) % (2 * math.pi) - math.pi)
        return _blend_frames(TURN_BLEND_S if turn > math.pi / 2 else BLEND_S, self.fps)

    def _done(self, stop: _Stop, activity: Activity, frames: int) -> None:
        if activity.grasp is not None:
            self.holding = True
        if activity.release is not None:
            self.holding = False
            self.item_at = "table" if stop.kind == "put-table" else "shelf"
        if stop.stage == scene.NEAR:
            self.near_frames += frames
        self.counts[stop.kind] = self.counts.get(stop.kind, 0) + 1
        self.last = stop.kind

    def plan(self) -> list[Segment]:
        segments: list[Segment] = []
        start, blend_in, heading = 0, 0, 0.0
        position: np.ndarray | None = None
        failures = 0
        while start + blend_in < self.n_frames:
            if failures > 40:
                raise _PlanningFailed(f"cannot place any activity after frame {start}")
            stage = self.draw_stage(start)
            kind = self.draw_kind(stage)
            if kind is None:
                failures += 1
                continue
            stop = self.stop(kind, stage)
            if position is None:  # the take opens with the person at the first stop
                position, heading = stop.target, stop.yaw
            tail = self._turn_blend(heading, stop.yaw)
            if np.linalg.norm(stop.target - position) < STAY_RADIUS:
                action = self.activity_segment(stop, start, blend_in if segments else 0, position)
                if action is None:
                    failures += 1
                    continue
                added = [action]
            else:
                walk = self.walk_segment(start, blend_in, position, stop.target, tail)
                if walk is None:
                    failures += 1
                    continue
                # The activity takes over halfway through the blend: start it there.
                handover = walk.end - tail + tail // 2
                origin = self._where([*segments, walk], handover)
                action = self.activity_segment(stop, walk.end - tail, tail, origin)
                if action is None:
                    failures += 1
                    continue
                added = [walk, action]
            segments += added
            failures = 0
            self._done(stop, self.lib.activity(action.clip), action.length - self.blend)
            start, blend_in = action.end - self.blend, self.blend
            position, heading = self._where(segments, start), stop.yaw
            self.position = position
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
        _, placed = library.segment_pose(seg, n)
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
        pose, placed = library.segment_pose(seg, n)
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
        own = library.labels(seg, np.arange(n))
        for i in range(n):
            if not old[i] or w[i] >= 0.5:
                labels[lo + i] = own[i]
        weight_out[idx] = 1.0
    if any(label is None for label in labels):
        raise ValueError(f"segments do not cover all {n_frames} frames")
    root_xy = root_path(library, segments, n_frames)
    root = np.concatenate([root_xy, root_z[:, None]], axis=1)
    return Pose(root, root_quat, spherical, revolute), labels  # type: ignore[arg-type]


def item_track(
    library: ClipLibrary,
    segments: list[Segment],
    link_pos: np.ndarray,
    link_quat: np.ndarray,
    first_rest: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) world centre of the item and (T,) whether the right hand holds it.

    It follows the hand (:data:`ITEM_OFFSET` in the right wrist link's frame) from
    each grasp frame to the next release frame and rests where it was let go (before
    the first grasp: where it is taken from; in a take where it never is, at
    ``first_rest``) otherwise.
    """
    n = len(link_pos)
    wrist = LINK["right_wrist"]
    hand = link_pos[:, wrist] + quat.rotate(link_quat[:, wrist], ITEM_OFFSET)
    events = []
    for seg in segments:
        activity = library.activity(seg.clip)
        if activity is None or seg.start >= n:
            continue
        for t, grasped in ((activity.grasp, True), (activity.release, False)):
            at = None if t is None else seg.start + round(t * library.fps)
            if at is not None and at < n:  # a grasp after the take's end does not happen
                events.append((at, grasped))
    holding = np.zeros(n, dtype=bool)
    item = np.empty((n, 3))
    rest = first_rest if not events else hand[events[0][0]]
    held, frame = False, 0
    for at, grasped in [*sorted(events), (n, False)]:
        if held:
            holding[frame:at] = True
            item[frame:at] = hand[frame:at]
        else:
            item[frame:at] = rest
        if at < n:
            held, rest = grasped, hand[at]
        frame = at
    return item, holding


def plan_take(
    library: ClipLibrary,
    rng: np.random.Generator,
    n_frames: int,
    max_attempts: int = 20,
    near_time: float = NEAR_TIME,
) -> Choreography:
    """Plan a take of ``n_frames`` frames at ``library.fps`` that keeps the view rule throughout.

    ``near_time`` is the share of frames the planner aims to give to activities on
    the near stage (0: the far stage only).
    """
    for attempt in range(1, max_attempts + 1):
        library.forget()
        planner = _Planner(library, rng, n_frames, near_time)
        # Never taken, the item stands on its board or the table, below the hand's spot.
        item_start = planner.item_world - [0.0, 0.0, GRIP_HEIGHT - scene.ITEM_HALF_EXTENTS[2]]
        try:
            segments = planner.plan()
        except _PlanningFailed:
            continue
        pose, labels = blend(library, segments, n_frames)
        link_pos, link_quat = library.fk.link_frames(pose)
        joints = retarget.kinect_joints(link_pos, link_quat)
        # Blending a squat into a walk can push a foot through the floor (so can a few
        # clip frames, by centimetres): lift the whole body out. A root shift moves
        # every joint alike.
        lift = np.maximum(0.0, -joints[..., 2].min(axis=1))
        root = pose.root_pos.copy()
        root[:, 2] += lift
        pose = Pose(root, pose.root_quat, pose.spherical, pose.revolute)
        joints[..., 2] += lift[:, None]
        link_pos = (
            link_pos + np.stack([np.zeros_like(lift), np.zeros_like(lift), lift], -1)[:, None]
        )
        walking = np.isin(labels, [WALK, CARRY])
        if scene.person_in_view(joints).all() and scene.clear_of_seats(joints[walking]).all():
            item, holding = item_track(library, segments, link_pos, link_quat, item_start)
            return Choreography(
                library.fps,
                segments,
                pose,
                labels,
                item,
                holding,
                attempts=attempt,
                notes={f"activity_{k}": v for k, v in sorted(planner.counts.items())},
            )
    raise RuntimeError(f"no take of {n_frames} frames stayed in view in {max_attempts} attempts")
