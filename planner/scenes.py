"""Seeded planning scenes: the robot, tables and a bookshelf as boxes, a recorded human, a reach task.

``make_scene(seed, index, robot, skeleton, timestamps, bones)`` is reproducible from
``(seed, index)`` alone. Obstacles are solid boxes in ``base_link`` (x forward, y left, z up):
a start table in front, a second table to one side (or none) and a bookshelf to the other,
at least 0.1 m apart. The task moves the gripper from a point above the start table to a
random goal above the second table, in front of the shelf, or elsewhere above the first
table; both ends are solved by the robot's IK and rejected unless collision-free with margin
(furniture, the robot's own body, a keep-out cube around the head camera).

The human is any skeleton sequence (T, J, 3). Dataset skeletons are in the camera optical
frame, and the head camera *is* the dataset camera, so ``frame="camera"`` puts torso and head
where that camera stood (``SceneParams.camera_torso`` / ``camera_tilt``) and maps the joints
with ``robot.camera_pose(reference)``. ``placement="near_path"`` then moves the whole sequence
(one rigid xy shift and yaw) so that the person passes close to the straight-line gripper
path, which makes every scene a real avoidance problem; ``"recorded"`` keeps it as filmed.

The defaults are drawn for the Fetch. :meth:`SceneParams.for_robot` fits them to another
robot's chain: distances scaled by its reach over the Fetch's, heights moved with its
shoulder (the reach's pivot), so that a Panda on the floor gets low tables within its reach
and a PR2 about the Fetch's; torso and head joints are set where the robot has joints of
those names (``torso_lift_joint``, ``head_tilt_joint``), and the IK starts from the Fetch's
ready arm or, for another chain, the middle of its joint limits.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hmpo.skeletons import KINECT_V2

from .arm_model import ArmModel
from .checks import sample_distances
from .geometry import Boxes, box_box, overlap_matrix
from .human import HumanMotion


@dataclass
class Scene:
    """One planning problem: robot reference pose, obstacles, task and the true human."""

    seed: int
    index: int
    reference: np.ndarray  # (n_dof,) full joint vector at the start
    q_start: np.ndarray  # (M,) planning joints at the start
    q_goal: np.ndarray  # (M,)
    start_xyz: np.ndarray
    goal_xyz: np.ndarray
    duration: float
    obstacles: Boxes
    obstacle_names: tuple[str, ...]
    human: HumanMotion
    camera_pose: np.ndarray  # (4, 4) optical frame in base_link

    def reference_at(self, q_plan: np.ndarray, model: ArmModel) -> np.ndarray:
        """The full joint vector with the planning joints set to ``q_plan``."""
        return model.full(q_plan, self.reference)[0]


def yaw_rotation(a: float) -> np.ndarray:
    """(3, 3) rotation by ``a`` radians about z (base_link up)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class SceneParams:
    """Ranges the generator draws from (metres, radians, seconds)."""

    table_height: tuple[float, float] = (0.68, 0.80)
    table_depth: tuple[float, float] = (0.5, 0.7)
    table_width: tuple[float, float] = (0.7, 1.0)
    table_distance: tuple[float, float] = (0.45, 0.65)
    shelf_size: tuple[float, float, float] = (0.35, 0.8, 1.7)
    shelf_distance: tuple[float, float] = (0.6, 0.8)
    second_table_prob: float = 0.8
    torso: tuple[float, float] = (0.0, 0.3)
    head_tilt: tuple[float, float] = (0.15, 0.45)
    # Torso and head tilt for camera-frame (dataset) skeletons: the dataset camera's pose.
    # Default: the demo room's Kinect, 1.05 m up (torso down) and pitched 5 deg down
    # (hmpo.demo.scene.CAMERA_PITCH_DEG); head_tilt_joint > 0 pitches the camera down.
    camera_torso: float = 0.0
    camera_tilt: float = float(np.deg2rad(5.0))
    start_height: tuple[float, float] = (0.15, 0.3)
    clearance: float = 0.05
    furniture_gap: float = 0.1
    human_gap: tuple[float, float] = (0.25, 0.5)
    # The person keeps this much (m, beyond a 0.08 m body radius) from the arm held at the
    # start during the first second and at the goal during the last: the fixed ends of the
    # task must be reachable without contact for a scene to be solvable.
    end_clearance: float = 0.15
    max_tries: int = 60
    # Task ends farther than this (m, horizontally) from ``reach_center_xy`` are redrawn.
    max_task_xy: float = 1.2
    reach_center_xy: tuple[float, float] = (0.0, 0.0)
    # Heights of the shelf goals (m).
    shelf_goal_height: tuple[float, float] = (0.8, 1.3)
    # With a recorded person: redraw a scene whose start arm the person comes within this
    # (m, beyond a 0.08 m body radius) of in the first ``start_clear_s`` (None: no check).
    # A robot that stands among the people (the Panda, 0.6 m in front of its camera) needs
    # it; the task stream could not even hold the arm still there.
    start_clearance: float | None = None
    start_clear_s: float = 1.0
    # With goals="view": the goal lies on the camera's ray to the person's body at a time drawn
    # from ``view_time`` (s into the task), at least ``view_camera_gap`` from the camera and
    # ``view_person_gap`` short of the person, within ``view_reach`` of the reach bound.
    view_time: tuple[float, float] = (1.0, 3.0)
    view_camera_gap: float = 0.4
    view_person_gap: float = 0.45
    view_reach: float = 0.85

    @classmethod
    def for_robot(cls, robot) -> SceneParams:
        """The defaults (the Fetch's) for the Fetch; for another robot, scaled to its chain's
        reach (:meth:`hmpo.robot.RobotModel.arm_reach`) about its pivot at the default pose:
        table distances by reach / the Fetch's reach (the shelf, which the furniture must
        keep apart from, stays where it is), heights shifted by the pivot's height above the
        Fetch's, tables at least 0.2 m high, three times the draws (a shorter reach rejects
        more of them); the torso where the spec's default pose has
        it (the Fetch's camera stands where the demo's Kinect did with its torso down)."""
        if robot.name == "fetch":
            return cls()
        reach = robot.arm_reach()
        if reach is None:
            raise ValueError(
                f"robot {robot.name!r}: its chain slides (a prismatic joint), so it has no "
                "reach bound to fit the scene to"
            )
        pivot_link, length = reach
        pivot = robot.link_pose(robot.default_pose, pivot_link)[0, :3, 3]
        scale = length / FETCH_REACH
        lift = float(pivot[2]) - FETCH_PIVOT_HEIGHT
        p = cls()

        def scaled(r):
            return tuple(float(v) * scale for v in r)

        def lifted(r, low=0.0):
            return tuple(max(low, float(v) + lift) for v in r)

        names = list(robot.joint_names)
        torso = "torso_lift_joint"
        camera_torso = float(robot.default_pose[names.index(torso)]) if torso in names else 0.0
        return replace(
            p, camera_torso=camera_torso, table_height=lifted(p.table_height, 0.2), table_distance=scaled(p.table_distance),
            max_task_xy=p.max_task_xy * scale, max_tries=3 * p.max_tries, start_clearance=0.05,
            reach_center_xy=(float(pivot[0]), float(pivot[1])),
            shelf_goal_height=lifted(p.shelf_goal_height, 0.2),
        )  # fmt: skip


# The Fetch's chain, which the defaults were drawn for: its reach bound (m) from the
# shoulder_pan_link and that link's height at the default pose (tests check both against
# hmpo.robot.load_fetch()).
FETCH_REACH = 1.11
FETCH_PIVOT_HEIGHT = 0.726


def _box(center, yaw, half) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.asarray(center, float), yaw_rotation(yaw), np.asarray(half, float)


def _collision_free(
    model: ArmModel, q_plan, reference, boxes: Boxes, margin: float, allowed=None
) -> bool:
    poses = model.box_poses(np.asarray(q_plan)[None], reference)
    hits = overlap_matrix(
        poses.centers, poses.rotations, model.box_half,
        boxes.centers, boxes.rotations, boxes.half_extents + margin,
    )[0]  # fmt: skip
    return not (hits if allowed is None else hits & allowed).any()


def _apart(boxes: Boxes, gap: float) -> bool:
    """Whether every pair of furniture boxes is at least ``gap`` apart (no overlapping tables)."""
    for a in range(len(boxes)):
        for b in range(a + 1, len(boxes)):
            d, _, _ = box_box(
                boxes.centers[a], boxes.rotations[a], boxes.half_extents[a] + gap,
                boxes.centers[b], boxes.rotations[b], boxes.half_extents[b],
            )  # fmt: skip
            if d > 0:
                return False
    return True


def _above_table(rng, c, R, h, height) -> np.ndarray:
    # The near half of the top (the side facing the robot, which sits at the origin).
    near = -np.sign((R.T @ -c)[0]) if abs((R.T @ -c)[0]) > 1e-9 else 1.0
    x = -near * rng.uniform(0.1, 0.8) * h[0]
    local = np.array([x, rng.uniform(-0.7, 0.7) * h[1], h[2]])
    return c + R @ local + np.array([0.0, 0.0, height])


# Arm out in front, elbow up, wrist pointing down: IK from here finds the natural table-top
# solutions rather than an elbow under the table.
READY_ARM = np.array([0.0, 0.1, 0.0, 1.4, 0.0, 1.0, 0.0])


def ready_arm(model: ArmModel) -> np.ndarray:
    """Where the IK starts: the Fetch's :data:`READY_ARM`, or for another robot the middle of
    its planning joints' limits (an arm half bent, away from every limit)."""
    if model.robot.name == "fetch":
        return READY_ARM
    return 0.5 * (model.lower + model.upper)


def collision_free_ik(
    rng: np.random.Generator,
    model: ArmModel,
    ref: np.ndarray,
    target: np.ndarray,
    obstacles: Boxes,
    clearance: float,
    tries: int = 6,
) -> np.ndarray | None:
    """A collision-free, in-limit IK solution for the gripper at ``target``, or None."""
    from hmpo.robot.ik import solve_arm_ik

    robot = model.robot
    arm = model.planning_joints
    ready = ready_arm(model)
    bc, bR, bh = model.body_boxes(ref)
    body = Boxes(bc, bR, bh)
    for attempt in range(tries):
        q_init = ref.copy()
        q_init[arm] = ready + (0.0 if attempt == 0 else rng.normal(0, 0.4, len(arm)))
        res = solve_arm_ik(
            robot, q_init, target, n_seeds=1 if attempt == 0 else 4,
            seed=int(rng.integers(1 << 30)),
        )  # fmt: skip
        if not res.converged:
            continue
        q = res.q[arm]
        if (q < model.lower + 0.02).any() or (q > model.upper - 0.02).any():
            continue
        if not _collision_free(model, q, ref, obstacles, clearance):
            continue
        if not _collision_free(model, q, ref, body, 0.0, model.body_allowed):
            continue
        return q.copy()
    return None


# What a scene's reach goes to: between the furniture, or into the camera's view of the person.
GOAL_KINDS = ("furniture", "view")


def make_scene(
    seed: int,
    index: int,
    model: ArmModel,
    skeleton: np.ndarray,
    timestamps: np.ndarray,
    bones=KINECT_V2.bones,
    frame: str = "base",
    placement: str = "near_path",
    params: SceneParams | None = None,
    goals: str = "furniture",
) -> Scene:
    """Scene ``index`` of the family ``seed`` with the given human sequence (T, J, 3).

    ``frame`` says whether ``skeleton`` is in ``"base"`` (base_link) or ``"camera"`` (head
    camera optical frame, as datasets store it) coordinates; for ``"camera"`` the torso and
    head tilt are ``params.camera_torso`` / ``camera_tilt`` (the dataset camera's pose)
    instead of random draws (for joints of those names the robot has). ``params`` defaults to
    :meth:`SceneParams.for_robot`. ``goals`` ``"furniture"`` reaches between the tables and
    the shelf; ``"view"`` (with ``placement="recorded"``) starts above the table and ends on
    the camera's line of sight to the person (:func:`_view_goal`), the paper's case of an arm
    that hides the person it works beside. Raises RuntimeError if no valid scene is found
    within ``params.max_tries`` draws (never seen with the defaults).
    """
    if goals not in GOAL_KINDS:
        raise ValueError(f"goals must be one of {GOAL_KINDS}, not {goals!r}")
    if goals == "view" and placement != "recorded":
        raise ValueError("goals='view' aims at the recorded person: needs placement='recorded'")
    robot = model.robot
    p = params or SceneParams.for_robot(robot)
    rng = np.random.default_rng([int(seed), int(index)])
    for _ in range(p.max_tries):
        ref = np.array(robot.default_pose, dtype=np.float64)
        names = list(robot.joint_names)
        torso, tilt = rng.uniform(*p.torso), rng.uniform(*p.head_tilt)
        if frame == "camera":
            # The head camera IS the dataset camera: put torso and head where that camera
            # stood, or a random tilt would rotate the person into (or above) the floor.
            torso, tilt = p.camera_torso, p.camera_tilt
        for joint, value in (("torso_lift_joint", torso), ("head_tilt_joint", tilt)):
            if joint in names:
                ref[names.index(joint)] = value
        side = rng.choice([-1.0, 1.0])
        boxes, labels = [], []
        th = rng.uniform(*p.table_height)
        half = np.array([rng.uniform(*p.table_depth), rng.uniform(*p.table_width), th]) / 2
        ang = side * rng.uniform(0.0, 0.35)
        d = rng.uniform(*p.table_distance) + half[0]
        boxes.append(
            _box([d * np.cos(ang), d * np.sin(ang), th / 2], ang + rng.normal(0, 0.15), half)
        )
        labels.append("table")
        if rng.uniform() < p.second_table_prob:
            th2 = rng.uniform(*p.table_height)
            half2 = np.array([rng.uniform(*p.table_depth), rng.uniform(*p.table_width), th2]) / 2
            ang2 = -side * rng.uniform(1.3, 1.6)
            d2 = rng.uniform(*p.table_distance) + half2[0]
            c2 = [d2 * np.cos(ang2), d2 * np.sin(ang2), th2 / 2]
            boxes.append(_box(c2, ang2 + rng.normal(0, 0.15), half2))
            labels.append("table")
        sd, sw, sh = p.shelf_size
        # The shelf stands on the other side of the robot from the second table.
        ang3 = side * rng.uniform(1.3, 1.8) if len(boxes) == 2 else -side * rng.uniform(1.0, 1.6)
        d3 = rng.uniform(*p.shelf_distance) + sd / 2
        boxes.append(
            _box([d3 * np.cos(ang3), d3 * np.sin(ang3), sh / 2], ang3, [sd / 2, sw / 2, sh / 2])
        )
        labels.append("bookshelf")
        obstacles = Boxes(
            np.array([b[0] for b in boxes]), np.array([b[1] for b in boxes]),
            np.array([b[2] for b in boxes]),
        )  # fmt: skip
        if not _apart(obstacles, p.furniture_gap):
            continue
        c0, R0, h0 = obstacles.centers[0], obstacles.rotations[0], obstacles.half_extents[0]
        start_xyz = _above_table(rng, c0, R0, h0, rng.uniform(*p.start_height))
        goal_kind = rng.integers(3) if len(boxes) == 3 else rng.choice([0, 2])
        if goal_kind == 0:
            k = 1 if len(boxes) == 3 else 0
            c, R, h = obstacles.centers[k], obstacles.rotations[k], obstacles.half_extents[k]
            goal_xyz = _above_table(rng, c, R, h, rng.uniform(0.1, 0.35))
        elif goal_kind == 1:
            c, R, h = obstacles.centers[0], obstacles.rotations[0], obstacles.half_extents[0]
            goal_xyz = _above_table(rng, c, R, h, rng.uniform(0.1, 0.35))
        else:
            c, R, h = obstacles.centers[-1], obstacles.rotations[-1], obstacles.half_extents[-1]
            face = R @ np.array(
                [-h[0] - rng.uniform(0.12, 0.22), rng.uniform(-0.5, 0.5) * h[1], 0.0]
            )
            goal_xyz = np.array([c[0] + face[0], c[1] + face[1], rng.uniform(*p.shelf_goal_height)])
        if goals == "view":
            goal_xyz = _view_goal(rng, model, ref, skeleton, timestamps, frame, p)
            if goal_xyz is None:
                continue
        centre = np.asarray(p.reach_center_xy, dtype=np.float64)
        if (
            np.linalg.norm(start_xyz[:2] - centre) > p.max_task_xy
            or np.linalg.norm(goal_xyz[:2] - centre) > p.max_task_xy
        ):
            continue
        q_start = collision_free_ik(rng, model, ref, start_xyz, obstacles, p.clearance)
        if q_start is None:
            continue
        ref = model.full(q_start, ref)[0]
        q_goal = collision_free_ik(rng, model, ref, goal_xyz, obstacles, p.clearance)
        if q_goal is None:
            continue
        dq = np.abs(q_goal - q_start) / model.velocity_limits
        duration = float(np.ceil(max(3.0, 3.0 * dq.max()) * 2) / 2)
        cam = robot.camera_pose(ref[None])[0]
        joints = np.asarray(skeleton, dtype=np.float64)
        if frame == "camera":
            joints = joints @ cam[:3, :3].T + cam[:3, 3]
        elif frame != "base":
            raise ValueError("frame must be 'base' or 'camera'")
        ts = np.asarray(timestamps, dtype=np.float64) - float(timestamps[0])
        bones_t = tuple((int(a), int(b)) for a, b in bones)
        if placement == "near_path":
            placed = None
            for _ in range(10):
                cand = _place_near_path(rng, model, ref, q_start, q_goal, duration, joints, ts, p)
                human = HumanMotion(ts, cand, bones_t)
                if ends_clear(model, ref, q_start, q_goal, duration, human, p.end_clearance):
                    placed = cand
                    break
            if placed is None:
                continue
            joints = placed
        elif placement != "recorded":
            raise ValueError("placement must be 'near_path' or 'recorded'")
        human = HumanMotion(ts, joints, bones_t)
        if p.start_clearance is not None and not _clear_during(
            model, ref, q_start, human, 0.0, p.start_clear_s, p.start_clearance
        ):
            continue
        return Scene(
            seed=int(seed), index=int(index), reference=ref, q_start=q_start, q_goal=q_goal,
            start_xyz=start_xyz, goal_xyz=goal_xyz, duration=duration, obstacles=obstacles,
            obstacle_names=tuple(labels), human=human, camera_pose=cam,
        )  # fmt: skip
    raise RuntimeError(f"no valid scene for seed {seed} index {index}")


def _view_goal(rng, model, ref, skeleton, timestamps, frame, p: SceneParams):
    """A gripper goal on the camera's ray to the person's body (the mean of the joints the
    recording has) at a time drawn from ``p.view_time``, between ``p.view_camera_gap`` from
    the camera and ``p.view_person_gap`` short of the person, and inside ``p.view_reach`` of
    the chain's reach about its pivot; None when that stretch of the ray is out of reach."""
    robot = model.robot
    cam = robot.camera_pose(ref[None])[0]
    ts = np.asarray(timestamps, dtype=np.float64) - float(timestamps[0])
    t = rng.uniform(*p.view_time)
    joints = np.asarray(skeleton, dtype=np.float64)[
        int(np.clip(np.searchsorted(ts, t), 0, len(ts) - 1))
    ]
    body = np.nanmean(joints, axis=0)
    if frame == "camera":
        body = cam[:3, :3] @ body + cam[:3, 3]
    origin = cam[:3, 3]
    ray = body - origin
    length = float(np.linalg.norm(ray))
    reach = robot.arm_reach()
    if reach is None or not np.isfinite(length) or length <= p.view_camera_gap:
        return None
    pivot = robot.link_pose(ref, reach[0])[0, :3, 3]
    # Points origin + s * ray within the reach sphere: |origin - pivot + s ray|^2 <= r^2.
    r = p.view_reach * reach[1]
    d = origin - pivot
    a, b, c = ray @ ray, 2.0 * d @ ray, d @ d - r * r
    disc = b * b - 4.0 * a * c
    if disc <= 0.0:
        return None
    lo = max((-b - np.sqrt(disc)) / (2.0 * a), p.view_camera_gap / length)
    hi = min((-b + np.sqrt(disc)) / (2.0 * a), 1.0 - p.view_person_gap / length)
    if lo >= hi:
        return None
    return origin + rng.uniform(lo, hi) * ray


def ends_clear(model, ref, q_start, q_goal, duration, human: HumanMotion, clearance) -> bool:
    """Whether the person keeps ``clearance`` beyond a 0.08 m body radius from the arm held at
    the start during the first second and at the goal during the last one."""
    for q, t0, t1 in ((q_start, 0.0, 1.0), (q_goal, duration - 1.0, duration)):
        if not _clear_during(model, ref, q, human, t0, t1, clearance):
            return False
    return True


def _clear_during(model, ref, q, human: HumanMotion, t0: float, t1: float, clearance) -> bool:
    """Whether the person keeps ``clearance`` beyond a 0.08 m body radius from the arm held at
    ``q`` over [t0, t1] (11 instants)."""
    times = np.linspace(t0, t1, 11)
    held = np.repeat(np.asarray(q, dtype=np.float64)[None], len(times), axis=0)
    no_obstacles = np.zeros((len(model.box_half), 0), dtype=bool)
    _, nearest = sample_distances(
        model, ref, held, Boxes.empty(), no_obstacles, human.at(times), human.bones, 0.0
    )
    return bool(np.all(nearest >= 0.08 + clearance))


def _place_near_path(rng, model, ref, q_start, q_goal, duration, joints, ts, p: SceneParams):
    # Rigid yaw + xy shift so the pelvis at a random mid-task time stands a chosen gap beyond
    # the straight-line gripper point at that time, on the far side from the robot.
    t_star = rng.uniform(0.3, 0.7) * duration
    s = t_star / duration
    s = 3 * s**2 - 2 * s**3
    q_mid = q_start + s * (q_goal - q_start)
    robot = model.robot
    T = robot.fk(model.full(q_mid, ref))[0]
    grip = T[robot.link_index(robot.end_effector), :3, 3]
    frame_i = int(np.clip(np.searchsorted(ts, t_star), 0, len(ts) - 1))
    pelvis = joints[frame_i, 0]
    direction = grip[:2] / max(np.linalg.norm(grip[:2]), 1e-6)
    target = grip[:2] + direction * rng.uniform(*p.human_gap) + rng.normal(0, 0.05, 2)
    # Turn the sequence so that the person walks across the robot's view (tangentially), not
    # into the robot's base, which no arm motion could avoid.
    i0 = int(np.clip(np.searchsorted(ts, t_star - 1.0), 0, len(ts) - 1))
    i1 = int(np.clip(np.searchsorted(ts, t_star + 1.0), 0, len(ts) - 1))
    walk = joints[i1, 0, :2] - joints[i0, 0, :2]
    if np.linalg.norm(walk) > 0.2:
        tangent = np.arctan2(direction[0], -direction[1]) + rng.choice([0.0, np.pi])
        yaw = tangent - np.arctan2(walk[1], walk[0]) + rng.normal(0, 0.3)
    else:
        yaw = rng.uniform(-np.pi, np.pi)
    R = yaw_rotation(yaw)
    out = (joints - np.array([pelvis[0], pelvis[1], 0.0])) @ R.T
    out[..., :2] += target
    return out
