"""The closed loop every planner evaluation runs: perceive, replan, execute, repeat.

At ``t = 0`` the loop asks ``perceive`` for a prediction and plans the whole task; then every
``config.replan_period`` it perceives again and re-optimises the rest of the plan
(:class:`~hmpo.planner.optimizer.Replanner`), until less than one period is left. ``perceive`` is
called as ``perceive(t_now, executed)`` where ``executed`` is the trajectory the arm has
followed so far (planning joints; before ``t = 0`` and at ``t_now`` it gives the start pose
and the current configuration, as :meth:`Trajectory.at` clamps), so a perceiver can render
the head camera's view of every past frame with the arm where it really was. It returns a
:class:`~hmpo.planner.human.HumanPrediction` in base_link.

The true human is never seen here: :func:`hmpo.planner.simulate.run_episode` and the closed-loop
evaluation (``closedloop/``) measure the executed trajectory against it afterwards.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .arm_model import ArmModel
from .config import PlannerConfig
from .human import HumanPrediction
from .optimizer import Planner, PlanResult, Replanner
from .scenes import Scene
from .trajectory import Trajectory

Perceive = Callable[[float, Trajectory], HumanPrediction]


@dataclass
class LoopResult:
    """The executed trajectory, every plan, and what the arm was told at each cycle."""

    trajectory: Trajectory
    plans: list[PlanResult]
    cycle_times: np.ndarray  # (C,) when each perception/plan happened
    predictions: list[HumanPrediction]  # (C,) the perceiver's answer at each cycle
    perceive_ms: np.ndarray  # (C,) wall time of each perception
    # (C,) when each cycle's plan took over the arm: the first at its cycle time, a replan at
    # its cycle time + the commit time; NaN for a cycle whose plan was not taken (none made,
    # or one outside the joint limits, which the replanner discards).
    takeover_times: np.ndarray

    @property
    def replan_ms(self) -> np.ndarray:
        """Wall time of each replan (the first, cold plan left out)."""
        return np.array([p.time_ms for p in self.plans[1:]], dtype=np.float64)

    def plan_in_force(self, t: float) -> int:
        """Index of the cycle whose plan the arm executes at time ``t`` (the last to take
        over by then; the first cycle's before any did)."""
        taken = np.flatnonzero(self.takeover_times <= t + 1e-9)
        return int(taken[-1]) if len(taken) else 0


def _still(q: np.ndarray, t: float) -> Trajectory:
    q = np.asarray(q, dtype=np.float64)
    return Trajectory(np.array([t - 1.0, t]), np.stack([q, q]), np.zeros((2, len(q))))


def run_loop(
    scene: Scene,
    model: ArmModel,
    config: PlannerConfig,
    perceive: Perceive,
    init: Trajectory | None = None,
) -> LoopResult:
    """Plan at t=0 from what ``perceive`` says, replan every period, return what ran."""
    planner = Planner(model, scene.obstacles, scene.reference, config)
    rp = Replanner(planner, scene.q_start, scene.q_goal, 0.0, scene.duration)
    times: list[float] = []
    predictions: list[HumanPrediction] = []
    perceive_ms: list[float] = []

    def look(t: float, executed: Trajectory) -> HumanPrediction:
        start = time.perf_counter()
        prediction = perceive(t, executed)
        perceive_ms.append(1e3 * (time.perf_counter() - start))
        times.append(t)
        predictions.append(prediction)
        return prediction

    rp.initial(look(0.0, _still(scene.q_start, 0.0)))
    if init is not None:
        rp.trajectory = init
    t = 0.0
    while rp.t_end - t - config.replan_period >= config.replan_period:
        if rp.replan(t, look(t, rp.trajectory.until(t) if t > 0 else rp.trajectory)) is None:
            break
        t += config.replan_period
    takeover = np.full(len(times), np.nan)
    takeover[0] = times[0]
    for c, plan in enumerate(rp.history[1:], start=1):  # plan c answered cycle c
        if plan.limits_ok:
            takeover[c] = times[c] + config.commit
    return LoopResult(
        rp.trajectory, rp.history, np.array(times), predictions, np.array(perceive_ms), takeover
    )
