"""PlannerConfig: every weight, radius and switch of the planner in one place.

The paper's *baseline planner* is this planner with the occlusion term off and a fixed capsule
radius: :meth:`PlannerConfig.baseline` returns that configuration; no other code path differs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class PlannerConfig:
    """Weights and parameters of the trajectory optimisation (SI units, radians)."""

    # Trajectory: waypoint spacing (20 segments over 3 s) and cost samples per segment.
    waypoint_dt: float = 0.15
    min_segments: int = 4
    samples_per_segment: int = 3
    # Cost weights w_i.
    w_smoothness: float = 1.0
    w_static: float = 1.0e7
    w_human: float = 3.0e5
    w_occlusion: float = 2.0
    w_limits: float = 1.0e5
    # Diagonal of D in the smoothness term; None = identity (one entry per planning joint).
    smoothness_diag: tuple[float, ...] | None = None
    # Clearance added to every obstacle in the cost (m); the dense checks rely on it.
    safety_margin: float = 0.04
    # Human capsules: r0 (occluded, alpha = 0) >= r1 (tracked, alpha = 1).
    use_confidence_radius: bool = True
    r0: float = 0.25
    r1: float = 0.12
    # Fixed radius of the baseline planner (used when use_confidence_radius is False).
    fixed_radius: float = 0.12
    # Not in the paper: a joint that the plan being optimised (its warm start) hides from the
    # camera counts as unseen in the confidence radius (alpha_j = c_j v_j, v_j its smooth
    # visibility behind the arm's boxes). The predictor's confidence forecasts visibility
    # from past images with the arm where it was; it cannot know where the new plan puts the
    # arm, and the closed loop's collisions are at hands the plan itself hid while their
    # confidence stood at about 0.9 (hmpo.closedloop.contact, README).
    plan_hidden_radius: bool = False
    # Occlusion term: on/off, soft visibility band around each camera->joint ray (m) and how
    # much more a joint the predictor is unsure about weighs in the visible share.
    use_occlusion: bool = True
    occlusion_margin: float = 0.0
    occlusion_width: float = 0.06
    occlusion_confidence_gain: float = 1.0
    # Limits: fraction of the velocity limits and position inset (rad) the optimiser aims for.
    velocity_scale: float = 0.9
    position_inset: float = 0.01
    # Occlusion is evaluated on every ``occlusion_stride``-th cost sample (it is the costliest
    # term and changes slowly along the trajectory).
    occlusion_stride: int = 3
    # Optimiser: "lbfgs" (hmpo.planner.solver, default) or "scipy" (L-BFGS-B, for comparison);
    # cost-evaluation budgets for the first plan and for each warm-started replan.
    solver: str = "lbfgs"
    max_evals_initial: int = 150
    max_evals_replan: int = 8
    # A warm-started plan still in collision after its budget (the newest prediction moved the
    # person into the plan's path, and eight evaluations are about three L-BFGS steps there)
    # continues for up to this many more evaluations; 0 turns that off. "In collision": its
    # static + human terms exceed a penetration of the whole safety margin held for one
    # waypoint segment (safety_margin^2 / n_segments), i.e. by the planner's own model the
    # arm would touch the real obstacle. About one replan in ten qualifies and the rest keep
    # the small budget (planner bench, seed 0: median latency +5 %, p95 +15 %).
    max_evals_rescue: int = 8
    max_step: float = 0.25
    # A cold-start plan whose collision terms stay above this tries detour initialisations.
    restart_threshold: float = 1e-7
    replan_period: float = 0.5
    # How far ahead of "now" a replan starts (the part already committed to the controller).
    # None: one replan period, as in ITOMP, where the next plan is computed while the robot
    # executes the current period. Anything above the worst replan latency is safe; 0.1 s is
    # several times the measured p95 and lets each new prediction act 0.4 s sooner.
    commit_time: float | None = 0.1

    @property
    def commit(self) -> float:
        return self.replan_period if self.commit_time is None else self.commit_time

    @property
    def capsule_radii(self) -> tuple[float, float]:
        """(r0, r1) of the human capsules: the fixed radius twice without confidence radii."""
        if self.use_confidence_radius:
            return self.r0, self.r1
        return self.fixed_radius, self.fixed_radius

    @classmethod
    def baseline(cls, **overrides) -> PlannerConfig:
        """The paper's baseline: no occlusion term, fixed capsule radius."""
        return replace(cls(use_occlusion=False, use_confidence_radius=False), **overrides)

    def with_(self, **overrides) -> PlannerConfig:
        """A copy with some fields changed."""
        return replace(self, **overrides)
