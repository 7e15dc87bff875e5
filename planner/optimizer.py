"""Trajectory optimisation (paper eq. 2) and ITOMP-style replanning every 0.5 s.

:class:`Objective` is ``sum_i w_i C_i(Q)`` as a function of the interior waypoint positions,
with its analytic gradient: the sampled configurations are linear in the waypoints
(:class:`hmpo.planner.trajectory.SplineBasis`), the collision terms give per-box pose gradients,
and the link Jacobians map those to joints. :class:`Planner` minimises it with the projected,
smoothness-preconditioned L-BFGS of :mod:`hmpo.planner.solver` (``solver="scipy"`` selects scipy's
L-BFGS-B for comparison): waypoint position limits are bounds, position/velocity limits on
the cost samples a penalty, and the result is then verified exactly (per-segment extrema).
:class:`Replanner` runs the incremental loop: every ``replan_period`` (0.5 s), while the
robot executes the part of the current plan it is committed to, the planner re-optimises the
rest from the state the robot will then be in, warm-started from the current plan, against
the newest human prediction.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import Bounds, minimize

from .arm_model import ArmModel
from .config import PlannerConfig
from .costs import human_collision_cost, limit_cost, smoothness_cost, static_collision_cost
from .geometry import Boxes, overlap_matrix
from .human import HumanPrediction, capsule_radius
from .occlusion_cost import joint_weights, occlusion_cost
from .solver import minimize_lbfgs
from .trajectory import SplineBasis, Trajectory, spline_basis, straight_line

TERMS = ("smoothness", "static", "human", "occlusion", "limits")


class Objective:
    """Weighted sum of the cost terms over the interior waypoints x ((n-1) * M,)."""

    def __init__(
        self,
        planner: Planner,
        basis: SplineBasis,
        t_start: float,
        q0: np.ndarray,
        v0: np.ndarray,
        qn: np.ndarray,
        prediction: HumanPrediction | None,
    ) -> None:
        cfg = planner.config
        self.planner = planner
        self.basis = basis
        self.cfg = cfg
        self.q0, self.v0, self.qn = q0, v0, qn
        self.vn = np.zeros_like(q0)
        M = len(q0)
        self.M = M
        self.D = np.ones(M) if cfg.smoothness_diag is None else np.asarray(cfg.smoothness_diag)
        self.times = t_start + basis.sample_tau
        n = basis.n
        # Sampled positions/velocities are A_int x + fixed part.
        self.A_int = np.ascontiguousarray(basis.A[:, 1:n])
        self.Ad_int = np.ascontiguousarray(basis.Ad[:, 1:n])
        self.q_fix = (
            np.outer(basis.A[:, 0], q0) + np.outer(basis.A[:, n], qn) + np.outer(basis.a0, v0)
        )
        self.qd_fix = (
            np.outer(basis.Ad[:, 0], q0) + np.outer(basis.Ad[:, n], qn) + np.outer(basis.ad0, v0)
        )
        model = planner.model
        self.lower = model.lower + cfg.position_inset
        self.upper = model.upper - cfg.position_inset
        self.vmax = model.velocity_limits * cfg.velocity_scale
        self.segments = np.zeros((len(self.times), 0, 2, 3))
        self.radius = np.zeros((len(self.times), 0))
        self.capsule_radius = self.radius
        # Occlusion samples: every stride-th cost sample, trapezoid weights on that grid.
        stride = max(1, int(cfg.occlusion_stride))
        idx = np.arange(0, len(self.times), stride)
        if idx[-1] != len(self.times) - 1:
            idx = np.append(idx, len(self.times) - 1)
        self.occ_idx = idx
        tw = np.diff(basis.sample_tau[idx])
        ow = np.zeros(len(idx))
        ow[:-1] += 0.5 * tw
        ow[1:] += 0.5 * tw
        self.occ_w = ow / ow.sum()
        self.occ_joints = np.zeros((len(idx), 0, 3))
        self.occ_weights = np.zeros((len(idx), 0))
        # What widen_where_the_plan_hides reads (set with plan_hidden_radius only): the
        # predicted joints at the occlusion samples, the confidences at every cost sample.
        self.visibility_joints: np.ndarray | None = None
        self.joint_confidence: np.ndarray | None = None
        if prediction is not None:
            r0, r1 = cfg.capsule_radii
            seg, rad = prediction.capsules_at(self.times, r0, r1, cfg.use_confidence_radius)
            # Swept-volume padding: within half a sample spacing of t_s every capsule endpoint
            # stays within its displacement bound, hence so does every point of the bone.
            half_dt = 0.5 * basis.h / basis.k
            seg_a, _ = prediction.capsules_at(self.times - half_dt, r0, r1, False)
            seg_b, _ = prediction.capsules_at(self.times + half_dt, r0, r1, False)
            sweep = np.maximum(
                np.linalg.norm(seg_a - seg, axis=-1).max(axis=-1),
                np.linalg.norm(seg_b - seg, axis=-1).max(axis=-1),
            )
            self.segments = seg
            self.capsule_radius = rad
            self.sweep = sweep
            self.base_radius = rad + cfg.safety_margin + sweep
            self.radius = self.base_radius.copy()
            if cfg.plan_hidden_radius and cfg.use_confidence_radius:
                self.bones = np.asarray(prediction.bones, dtype=np.intp)
                self.visibility_joints = np.ascontiguousarray(
                    prediction.joints_at(self.times[self.occ_idx])
                )
                self.joint_confidence = prediction.confidence_at(self.times)
            if cfg.use_occlusion and cfg.w_occlusion > 0:
                occ_t = self.times[self.occ_idx]
                self.occ_joints = np.ascontiguousarray(prediction.joints_at(occ_t))
                self.occ_weights = joint_weights(
                    prediction.confidence_at(occ_t),
                    self.occ_joints.shape[:2],
                    cfg.occlusion_confidence_gain,
                )
        self.evaluations = 0

    def widen_where_the_plan_hides(self, trajectory: Trajectory) -> None:
        """With ``plan_hidden_radius`` (and confidence radii): the capsule radii again, every
        joint that ``trajectory`` (the warm start) hides from the camera counted as unseen,
        alpha_j = c_j v_j with v_j the occlusion term's smooth visibility at its samples
        (linear in between; c_j = 1 from a predictor without confidences)."""
        if self.visibility_joints is None:
            return
        cfg, planner = self.cfg, self.planner
        model = planner.model
        idx = self.occ_idx
        poses = model.box_poses(trajectory.at(self.times[idx])[0], planner.reference)
        joints = self.visibility_joints
        seen = np.empty(joints.shape[:2])
        occlusion_cost(
            poses.centers, poses.rotations, model.box_half, planner.occluder, planner.camera,
            joints, np.ones(joints.shape[:2]), self.occ_w, cfg.occlusion_margin,
            cfg.occlusion_width, visibility=seen,
        )  # fmt: skip
        samples = np.arange(len(self.times))
        seen = np.stack([np.interp(samples, idx, seen[:, j]) for j in range(seen.shape[1])], 1)
        conf = self.joint_confidence
        alpha = seen if conf is None else np.clip(conf, 0.0, 1.0) * seen
        b = self.bones
        r0, r1 = cfg.capsule_radii
        self.capsule_radius = capsule_radius(0.5 * (alpha[:, b[:, 0]] + alpha[:, b[:, 1]]), r0, r1)
        self.base_radius = self.capsule_radius + cfg.safety_margin + self.sweep
        self.radius = self.base_radius.copy()

    def pad_for_robot_motion(self, trajectory: Trajectory) -> None:
        """Grow the capsules by how far any arm-box point can move in half a sample spacing
        along ``trajectory`` (the warm start): the robot's share of the swept volume."""
        if self.segments.shape[1] == 0:
            return
        speed = self.trajectory_speed(trajectory)
        self.radius = self.base_radius + (0.5 * self.basis.h / self.basis.k) * speed[:, None]

    def trajectory_speed(self, trajectory: Trajectory) -> np.ndarray:
        """Per-sample bound (S,) on arm-box point speed (m/s) from exact segment speed maxima."""
        per_seg = trajectory.segment_speed_bounds() @ self.planner.model.lever
        seg = np.minimum(
            np.searchsorted(trajectory.times, self.times, side="right") - 1, len(per_seg) - 1
        )
        return per_seg[np.clip(seg, 0, None)]

    def full_positions(self, x: np.ndarray) -> np.ndarray:
        return np.vstack([self.q0[None], x.reshape(-1, self.M), self.qn[None]])

    def trajectory(self, x: np.ndarray) -> Trajectory:
        P = self.full_positions(x)
        V = self.basis.velocities(P, self.v0, self.vn)
        times = self.times[0] + self.basis.h * np.arange(self.basis.n + 1)
        return Trajectory(times, P, V)

    def evaluate(self, x: np.ndarray, want_terms: bool = False):
        """(value, gradient) or, with ``want_terms``, also unweighted term values and a(t)."""
        self.evaluations += 1
        cfg = self.cfg
        X = x.reshape(-1, self.M)
        q = self.A_int @ X + self.q_fix
        qd = self.Ad_int @ X + self.qd_fix
        planner = self.planner
        model = planner.model
        poses = model.box_poses(q, planner.reference)
        sw = self.basis.sample_w
        shape = poses.centers.shape[:2] + (6,)
        terms = dict.fromkeys(TERMS, 0.0)
        alpha = None
        half = model.box_half
        # Each kernel accumulates into its own buffer so that the weights apply per term.
        total_wrench = np.zeros(shape)
        if cfg.w_static > 0:
            ws = np.zeros(shape)
            terms["static"], _ = static_collision_cost(
                poses.centers, poses.rotations, half, planner.static_boxes, planner.allowed, sw, ws
            )
            total_wrench += cfg.w_static * ws
        if cfg.w_human > 0 and self.segments.shape[1]:
            wh = np.zeros(shape)
            terms["human"], _ = human_collision_cost(
                poses.centers, poses.rotations, half, self.segments, self.radius, sw, wh
            )
            total_wrench += cfg.w_human * wh
        if self.occ_joints.shape[1]:
            idx = self.occ_idx
            wo = np.zeros((len(idx),) + shape[1:])
            terms["occlusion"], _, alpha = occlusion_cost(
                np.ascontiguousarray(poses.centers[idx]),
                np.ascontiguousarray(poses.rotations[idx]), half, planner.occluder,
                planner.camera, self.occ_joints, self.occ_weights, self.occ_w,
                cfg.occlusion_margin, cfg.occlusion_width, wo,
            )  # fmt: skip
            total_wrench[idx] += cfg.w_occlusion * wo
        gq = model.joint_grad(total_wrench, poses)
        lim, gl_q, gl_qd = limit_cost(q, qd, self.lower, self.upper, self.vmax)
        terms["limits"] = lim
        gq += cfg.w_limits * gl_q
        gqd = cfg.w_limits * gl_qd
        P = self.full_positions(x)
        smooth, gP = smoothness_cost(self.basis, P, self.v0, self.vn, self.D)
        terms["smoothness"] = smooth
        n = self.basis.n
        grad = cfg.w_smoothness * gP[1:n] + self.A_int.T @ gq + self.Ad_int.T @ gqd
        value = (
            cfg.w_smoothness * smooth
            + cfg.w_static * terms["static"]
            + cfg.w_human * terms["human"]
            + cfg.w_occlusion * terms["occlusion"]
            + cfg.w_limits * lim
        )
        if want_terms:
            return value, grad.ravel(), terms, alpha
        return value, grad.ravel()


@dataclass
class PlanResult:
    """One optimisation: the trajectory, its unweighted cost terms and bookkeeping."""

    trajectory: Trajectory
    terms: dict[str, float]
    cost: float
    iterations: int
    evaluations: int
    time_ms: float
    limits_ok: bool
    alpha: np.ndarray | None = None
    info: dict = field(default_factory=dict)


class Planner:
    """Optimisation-based planner for the arm against static boxes and a predicted human.

    ``reference`` fixes the non-planning joints (torso, head), hence the camera and body boxes.
    The robot's own body boxes join the static obstacles, except for pairs that already overlap
    at the start configuration (links mounted on the torso, loose OBBs of a folded arm).
    """

    def __init__(
        self,
        model: ArmModel,
        obstacles: Boxes,
        reference: np.ndarray,
        config: PlannerConfig | None = None,
    ) -> None:
        self.model = model
        self.config = config or PlannerConfig()
        self.reference = np.asarray(reference, dtype=np.float64).copy()
        self.obstacles = obstacles
        bc, bR, bh = model.body_boxes(self.reference)
        self.body = Boxes(bc, bR, bh)
        m = self.config.safety_margin
        self.static_boxes = obstacles.inflated(m).concat(self.body.inflated(0.5 * m))
        self.allowed = np.ones((len(model.box_half), len(self.static_boxes)), dtype=np.bool_)
        # The finger boxes sit inside the gripper's line-of-sight shadow: skip them.
        self.occluder = np.array(["finger" not in n for n in model.box_names], dtype=np.bool_)
        cam = model.robot.camera_pose(self.reference[None])[0]
        self.camera = np.ascontiguousarray(cam[:3, 3])
        self.camera_pose = cam

    def set_start(self, q_start: np.ndarray) -> None:
        """Ignore arm-body pairs that overlap at ``q_start`` (they cannot be planned away)."""
        poses = self.model.box_poses(np.asarray(q_start)[None], self.reference)
        n_obs = len(self.obstacles)
        self.allowed[:] = True
        self.allowed[:, n_obs:] = self.model.body_allowed
        touching = overlap_matrix(
            poses.centers, poses.rotations, self.model.box_half,
            self.static_boxes.centers[n_obs:], self.static_boxes.rotations[n_obs:],
            self.static_boxes.half_extents[n_obs:],
        )[0]  # fmt: skip
        self.allowed[:, n_obs:] &= ~touching

    def n_segments(self, duration: float) -> int:
        return max(self.config.min_segments, int(round(duration / self.config.waypoint_dt)))

    def plan(
        self,
        q_start: np.ndarray,
        q_goal: np.ndarray,
        t_start: float,
        t_end: float,
        v_start: np.ndarray | None = None,
        prediction: HumanPrediction | None = None,
        init: Trajectory | None = None,
        max_evals: int | None = None,
    ) -> PlanResult:
        """Optimise a trajectory from (q_start, v_start) at t_start to q_goal at rest at t_end.

        ``init`` warm-starts (resampled at the new waypoint times); a warm start that ends in
        collision continues for ``config.max_evals_rescue`` more evaluations. Without it (a
        cold start) the straight line is optimised first; if that ends in collision, detours through
        raised / lowered / swung mid-points are optimised too and the cheapest plan wins
        (the straight line through a table is a local minimum no gradient step leaves).
        """
        tic = time.perf_counter()
        cfg = self.config
        q_start = np.asarray(q_start, dtype=np.float64)
        q_goal = np.asarray(q_goal, dtype=np.float64)
        v_start = np.zeros_like(q_start) if v_start is None else np.asarray(v_start, float)
        n = self.n_segments(t_end - t_start)
        h = (t_end - t_start) / n
        basis = spline_basis(n, round(h, 12), cfg.samples_per_segment)
        obj = Objective(self, basis, t_start, q_start, v_start, q_goal, prediction)
        knots = t_start + h * np.arange(n + 1)
        budget = cfg.max_evals_initial if max_evals is None else max_evals
        if init is not None:
            best = self._solve(obj, init.at(knots[1:n])[0], budget)
            terms = best[2]
            if (
                cfg.max_evals_rescue > 0
                and terms["static"] + terms["human"] > cfg.safety_margin**2 / n
            ):
                # The same objective (capsules padded for the warm start's motion, as in the
                # first run): L-BFGS never increases it, so the continuation is kept as it ends.
                more = self._solve(obj, best[0], cfg.max_evals_rescue, pad=False)
                best = more[:4] + (best[4] + more[4], best[5] + more[5], more[6])
        else:
            line = straight_line(q_start, q_goal, knots)[1:n]
            best = self._solve(obj, line, budget)
            if best[2]["static"] + best[2]["human"] > cfg.restart_threshold:
                bump = np.sin(np.pi * (knots[1:n] - t_start) / (t_end - t_start))[:, None]
                for detour in _detours(len(q_start)):
                    cand = self._solve(obj, line + bump * detour[None], budget)
                    if cand[1] < best[1]:
                        best = cand
        x, value, terms, alpha, iters, evals, message = best
        traj = obj.trajectory(x)
        pos, vel = traj.limit_violation(
            self.model.lower, self.model.upper, self.model.velocity_limits
        )
        return PlanResult(
            trajectory=traj,
            terms=terms,
            cost=float(value),
            iterations=iters,
            evaluations=evals,
            time_ms=(time.perf_counter() - tic) * 1e3,
            limits_ok=bool(pos <= 1e-9 and vel <= 1e-9),
            alpha=alpha,
            info={"message": message, "n_segments": n},
        )

    def _solve(self, obj: Objective, x0: np.ndarray, budget: int, pad: bool = True):
        """Minimise ``obj`` from waypoints x0 (n-1, M); (x, value, terms, a, its, evals, msg).

        ``pad``: first grow the capsules for the robot's motion along x0 (off to continue a
        previous run on the same objective).
        """
        cfg = self.config
        n = obj.basis.n
        lo = np.tile(obj.lower, n - 1)
        hi = np.tile(obj.upper, n - 1)
        x0 = np.clip(np.asarray(x0, dtype=np.float64).ravel(), lo, hi)
        if pad:
            start = obj.trajectory(x0)
            obj.widen_where_the_plan_hides(start)
            obj.pad_for_robot_motion(start)
        if cfg.solver == "scipy":
            res = minimize(
                obj.evaluate, x0, jac=True, method="L-BFGS-B", bounds=Bounds(lo, hi),
                options={"maxfun": budget, "maxiter": budget, "maxcor": 10, "ftol": 1e-9},
            )  # fmt: skip
            x, iters, message, evals = res.x, int(res.nit), str(res.message), int(res.nfev)
        elif cfg.solver == "lbfgs":
            pre = _preconditioner(obj.basis, cfg.w_smoothness, obj.D)
            sol = minimize_lbfgs(obj.evaluate, x0, lo, hi, pre, budget, max_step=cfg.max_step)
            x, iters, message, evals = sol.x, sol.iterations, sol.message, sol.evaluations
        else:
            raise ValueError(f"unknown solver {cfg.solver!r}")
        value, _, terms, alpha = obj.evaluate(x, want_terms=True)
        return x, float(value), terms, alpha, iters, evals, message


def _detours(M: int) -> list[np.ndarray]:
    """Mid-point offsets (rad) for cold-start restarts: shoulder lift up/down, pan either way.

    Joint order is the Fetch arm's (pan, lift, ...); other arms get offsets on their first two
    joints, which is what these two mean for any shoulder.
    """
    out = []
    for joint, amount in ((1, -0.6), (1, 0.5), (0, 0.6), (0, -0.6)):
        if joint < M:
            d = np.zeros(M)
            d[joint] = amount
            out.append(d)
    return out


def _preconditioner(basis: SplineBasis, w_smooth: float, D: np.ndarray):
    """x -> A^-1 x with A the smoothness Hessian over interior waypoints (per joint D_m)."""
    U, lam = _smoothness_eigen(basis.n, basis.h, basis.k)
    M = len(D)
    scale = w_smooth * np.asarray(D, dtype=np.float64)
    lam_max = float(lam.max() * scale.max())
    inv = 1.0 / (lam[:, None] * scale[None] + 1e-6 * lam_max)

    def apply(g: np.ndarray) -> np.ndarray:
        G = g.reshape(-1, M)
        return (U @ (inv * (U.T @ G))).ravel()

    return apply


_EIGEN_CACHE: dict[tuple[int, float, int], tuple[np.ndarray, np.ndarray]] = {}


def _smoothness_eigen(n: int, h: float, k: int) -> tuple[np.ndarray, np.ndarray]:
    key = (n, h, k)
    if key not in _EIGEN_CACHE:
        basis = spline_basis(n, h, k)
        Gi = basis.G[:, 1:n]
        H = 2.0 * (Gi.T * basis.gw) @ Gi / basis.duration
        lam, U = np.linalg.eigh(H)
        if len(_EIGEN_CACHE) > 64:
            _EIGEN_CACHE.clear()
        _EIGEN_CACHE[key] = (U, np.maximum(lam, 0.0))
    return _EIGEN_CACHE[key]


class Replanner:
    """The incremental loop: plan once, then every ``replan_period`` re-optimise the rest.

    :meth:`replan` is called at ``t_now`` with the newest prediction; it optimises the plan
    from ``t_now + config.commit`` (where the robot will be when the result is ready: ITOMP
    uses one full period, the default 0.1 s is several times the replan latency) to the goal,
    warm-started from the current plan, and splices it in. A result that breaks the limits is
    discarded and the previous plan kept.
    """

    def __init__(
        self,
        planner: Planner,
        q_start: np.ndarray,
        q_goal: np.ndarray | None,
        t_start: float,
        t_end: float,
        goal_xyz: np.ndarray | None = None,
    ) -> None:
        self.planner = planner
        self.t_end = float(t_end)
        self.t_start = float(t_start)
        self.q_start = np.asarray(q_start, dtype=np.float64)
        planner.set_start(self.q_start)
        self.trajectory: Trajectory | None = None
        self.history: list[PlanResult] = []
        if q_goal is None and goal_xyz is None:
            raise ValueError("give q_goal or goal_xyz")
        self.q_goal = self.q_start.copy() if q_goal is None else np.asarray(q_goal, float)
        self.goal_xyz = None
        if goal_xyz is not None:
            self.set_goal_xyz(goal_xyz)

    def set_goal_xyz(self, goal_xyz: np.ndarray, link: str | None = None) -> bool:
        """Goal set by a gripper position (``link``: default the robot's end effector, the
        Fetch's gripper_link): IK warm-started from the current goal (so the goal
        configuration moves continuously when the target does). Returns IK convergence; on
        failure the previous goal configuration is kept."""
        from hmpo.robot.ik import solve_arm_ik

        model = self.planner.model
        link = model.robot.end_effector if link is None else link
        q_init = model.full(self.q_goal, self.planner.reference)[0]
        res = solve_arm_ik(model.robot, q_init, np.asarray(goal_xyz, float), link=link, n_seeds=1)
        if not res.converged:
            res = solve_arm_ik(model.robot, q_init, np.asarray(goal_xyz, float), link=link)
        if res.converged:
            self.q_goal = np.asarray(res.q, float)[model.planning_joints]
            self.goal_xyz = np.asarray(goal_xyz, float)
        return bool(res.converged)

    def initial(self, prediction: HumanPrediction | None) -> PlanResult:
        """The first plan, from the straight line, with the larger iteration budget."""
        res = self.planner.plan(
            self.q_start, self.q_goal, self.t_start, self.t_end, None, prediction
        )
        self.trajectory = res.trajectory
        self.history.append(res)
        return res

    def replan(self, t_now: float, prediction: HumanPrediction | None) -> PlanResult | None:
        """Re-optimise from t_now + commit time; None once less than one period is left."""
        if self.trajectory is None:
            raise RuntimeError("call initial() first")
        cfg = self.planner.config
        t_next = t_now + cfg.commit
        if self.t_end - t_now - cfg.replan_period < cfg.replan_period:
            return None
        q, qd = self.trajectory.at(np.array([t_next]))
        res = self.planner.plan(
            q[0], self.q_goal, t_next, self.t_end, qd[0], prediction,
            init=self.trajectory, max_evals=cfg.max_evals_replan,
        )  # fmt: skip
        self.history.append(res)
        if res.limits_ok:
            self.trajectory = self.trajectory.until(t_next).then(res.trajectory)
        return res
