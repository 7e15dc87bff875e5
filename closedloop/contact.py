"""The closest approach of an episode: which bone of the person the arm came nearest, whether
the arm hid that bone from the head camera then, and what the planner had been told about it.

A collision or near miss has two possible causes that the paper's confidence radius treats
differently: the arm came close to a part of the person it could not see (a low confidence
should have widened that capsule), or to a part it saw but whose motion the predictor got
wrong (the confidence, a forecast of visibility, says nothing about that). The record below
tells them apart, per episode, from the plan that was being executed at that moment: the
prediction of the last cycle whose plan had taken over the arm by then (a replan at ``t``
changes the trajectory from ``t`` + the commit time on).
"""

from __future__ import annotations

import numpy as np

from hmpo.closedloop.tasks import BODY_RADIUS, Task
from hmpo.planner.arm_model import ArmModel
from hmpo.planner.checks import sample_distances
from hmpo.planner.geometry import Boxes
from hmpo.planner.loop import LoopResult
from hmpo.renderers import JointState


def bone_distances(
    model: ArmModel,
    reference: np.ndarray,
    q_plan: np.ndarray,
    joints: np.ndarray,
    bones: np.ndarray,
    radius: float = BODY_RADIUS,
) -> np.ndarray:
    """(B,) distance (m) between the arm at planning joints ``q_plan`` (M,) and the capsule
    of radius ``radius`` around each bone of ``joints`` (J, 3); negative = penetration."""
    none = Boxes(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)))
    allowed = np.ones((len(model.box_half), 0), dtype=np.bool_)
    q = np.asarray(q_plan, dtype=np.float64)[None]
    j = np.asarray(joints, dtype=np.float64)[None]
    out = np.empty(len(bones))
    for b, bone in enumerate(np.asarray(bones, dtype=np.intp)):
        _, dh = sample_distances(model, reference, q, none, allowed, j, bone[None], radius)
        out[b] = dh[0]
    return out


def closest_approach(
    task: Task,
    loop: LoopResult,
    model: ArmModel,
    states_at,
    times: np.ndarray,
    separation: np.ndarray,
) -> dict:
    """The episode's closest approach, at the smallest sample of ``separation`` (S,) over
    ``times`` (S,): time, separation, the bone (joint indices) nearest the arm then, whether
    the arm hid either of its joints in the frame nearest that time (``hidden``), and from
    the plan in force (:meth:`~hmpo.planner.loop.LoopResult.plan_in_force`): the age of its
    prediction, the confidence it gave the bone (mean of its two joints; None from a
    predictor that gives none) and its error there (mean distance of the two joints from
    the recording)."""
    scene = task.scene
    s = int(np.argmin(separation))
    t = float(times[s])
    q = loop.trajectory.at(np.array([t]))[0][0]
    truth = scene.human.at(np.array([t]))[0]
    bones = np.asarray(scene.human.bones, dtype=np.intp)
    nearest = int(np.argmin(bone_distances(model, scene.reference, q, truth, bones)))
    pair = bones[nearest]
    frame = int(np.argmin(np.abs(task.truth_times - t)))
    states = np.asarray(states_at(int(task.frames[frame]), model.full(q, scene.reference)[0]))
    c = loop.plan_in_force(t)
    prediction = loop.predictions[c]
    conf = prediction.confidence_at(np.array([t]))
    predicted = prediction.joints_at(np.array([t]))[0][pair]
    return {
        "time_s": t,
        "separation_m": float(separation[s]),
        "bone": [int(pair[0]), int(pair[1])],
        "hidden": bool((states[pair] == JointState.OCCLUDED).any()),
        "prediction_age_s": t - float(loop.cycle_times[c]),
        "confidence": None if conf is None else float(conf[0][pair].mean()),
        "prediction_error_m": float(np.linalg.norm(predicted - truth[pair], axis=-1).mean()),
    }


# An episode without a collision whose closest approach is nearer than this (m) is a near miss.
NEAR_MISS_M = 0.05


def _group(records: list[dict]) -> dict:
    def median(key: str) -> float:
        v = [r[key] for r in records if r[key] is not None]
        return float(np.median(v)) if v else float("nan")

    return {
        "n": len(records),
        "hidden": sum(r["hidden"] for r in records),
        "confidence_median": median("confidence"),
        "prediction_error_m_median": median("prediction_error_m"),
        "prediction_age_s_median": median("prediction_age_s"),
    }


def approach_summary(episodes: list[dict]) -> dict:
    """The closest approaches of a configuration's episodes, in three groups: ``collisions``
    (the episode's ``collision``), ``near_misses`` (no collision, min separation below
    :data:`NEAR_MISS_M`) and ``all``; per group the count, how many at a bone the arm hid,
    and the medians of the planner's confidence for the bone, the prediction's error there
    and its age."""
    records = [(e, e["closest_approach"]) for e in episodes if e.get("closest_approach")]
    collided = [a for e, a in records if e["collision"]]
    near = [a for e, a in records if not e["collision"] and e["min_separation_m"] < NEAR_MISS_M]
    return {
        "near_miss_m": NEAR_MISS_M,
        "collisions": _group(collided),
        "near_misses": _group(near),
        "all": _group([a for _, a in records]),
    }
