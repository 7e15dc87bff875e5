"""The demo person's activities at places: scripted posture keys -> procedural motion clips.

An activity is scripted as a series of *moves*: each sets some posture
channels of :class:`hmpo.demo.body.Posture` (hand targets, leg and chest
angles, where the head looks) to new values over a duration, the others
holding theirs. Between two keys a channel follows a minimum-jerk profile
(10 s^3 - 15 s^4 + 6 s^5), the smooth bell-shaped speed of human reaching
movements (Flash & Hogan 1985), and rests at every key. The script is
sampled at :data:`KEY_HZ`, posed by :func:`hmpo.demo.body.pose` and wrapped
as a one-shot :class:`~hmpo.demo.mocap.MotionClip`, so the choreography
places and blends it exactly as it does a DeepMimic clip.

Every activity is scripted in its own clip frame (y up, x forward, z to the
person's right) with the person standing at the origin facing +x, the place's
furniture in front (:class:`Place`). Durations, heights and hand targets are
drawn from the generator handed in, so each performance differs. An activity
also says when the right hand takes hold of the carried item and when it lets
go (``grasp`` / ``release``, clip seconds), and which label each stretch has.

Labels (:data:`LABELS`) name what the person does, as the real datasets'
labels do: ``take-item``, ``put-down-item`` (on the table), ``put-back-item``
(into the shelf), ``work-at-table``, ``open-cabinet``, ``close-cabinet``,
``sit-down``, ``sit``, ``stand-up``, ``pick-up`` (from the floor), ``wave``
and ``point`` (at the robot), and for the walks ``walk`` and ``carry`` (with
the item in hand). Their hand / whole-body kinds are in
``hmpo/action_kinds.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hmpo.demo import body
from hmpo.demo.mocap import MotionClip

KEY_HZ = 20.0  # key poses per second of a scripted clip
SETTLE_S = 0.6  # s of standing still that ends the activities whose root moves (a blend's length)
SWAY_M = 0.02  # m, amplitude of each of the two sinusoids of the body's sway per axis
WALK, CARRY = "walk", "carry"
LABELS: tuple[str, ...] = (
    WALK, CARRY, "take-item", "put-down-item", "put-back-item", "work-at-table",
    "open-cabinet", "close-cabinet", "sit-down", "sit", "stand-up", "pick-up", "wave", "point",
)  # fmt: skip

_CHANNELS = ("hip", "knee", "lean", "twist", "look", "right", "left", "feet", "yaw")
# A hand held in front of the chest, carrying the item (clip frame, standing).
HOLD_RIGHT = np.array([0.3, 1.08, 0.14])


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress 10 s^3 - 15 s^4 + 6 s^5 for s in [0, 1] (clipped outside)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def standing(look_at: tuple[float, float, float] = (2.0, 1.5, 0.0)) -> dict[str, np.ndarray]:
    """Channel values of a person standing at ease, looking at ``look_at``."""
    return {
        "hip": np.array(0.0),
        "knee": np.array(0.05),
        "lean": np.array(0.0),
        "twist": np.array(0.0),
        "look": np.asarray(look_at, dtype=np.float64),
        "right": body.rest_hand("right")[0],
        "left": body.rest_hand("left")[0],
        "feet": np.zeros(2),
        "yaw": np.array(0.0),
    }


@dataclass
class Script:
    """Keys of the posture channels over time, built move by move."""

    start: dict[str, np.ndarray]
    label: str
    tempo: float = 1.0  # every duration is multiplied by this
    t: float = 0.0
    keys: dict[str, list[tuple[float, np.ndarray]]] = field(default_factory=dict)
    labels: list[tuple[float, str]] = field(default_factory=list)
    marks: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.keys = {c: [(0.0, np.asarray(self.start[c], dtype=np.float64))] for c in _CHANNELS}
        self.labels = [(0.0, self.label)]

    def now(self, channel: str) -> np.ndarray:
        return self.keys[channel][-1][1]

    def move(self, duration: float, label: str | None = None, **values) -> Script:
        """Take the named channels to ``values`` over ``duration`` s; the others hold."""
        if label is not None and label != self.labels[-1][1]:
            self.labels.append((self.t, label))
        unknown = set(values) - set(_CHANNELS)
        if unknown:
            raise ValueError(f"unknown posture channels {sorted(unknown)}")
        self.t += duration * self.tempo
        for channel in _CHANNELS:
            value = values.get(channel, self.now(channel))
            self.keys[channel].append((self.t, np.asarray(value, dtype=np.float64)))
        return self

    def hold(self, duration: float, label: str | None = None) -> Script:
        return self.move(duration, label)

    def mark(self, name: str) -> Script:
        self.marks[name] = self.t
        return self

    def sample(self, times: np.ndarray) -> body.Posture:
        """Posture at ``times`` (s): minimum-jerk between consecutive keys of each channel."""
        out = {}
        for channel, keys in self.keys.items():
            t = np.array([k[0] for k in keys])
            v = np.stack([k[1] for k in keys])
            i = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 2)
            span = np.maximum(t[i + 1] - t[i], 1e-9)
            s = minimum_jerk((times - t[i]) / span)
            s = s.reshape(s.shape + (1,) * (v.ndim - 1))
            out[channel] = v[i] + s * (v[i + 1] - v[i])
        return body.Posture(
            hip_flex=out["hip"],
            knee_flex=out["knee"],
            lean=out["lean"],
            twist=out["twist"],
            look=out["look"],
            right_hand=out["right"],
            left_hand=out["left"],
            root_xz=out["feet"],
            yaw=out["yaw"],
        )


@dataclass(frozen=True)
class Activity:
    """A scripted performance: its clip, its labels and when the right hand holds the item."""

    name: str  # the first label
    clip: MotionClip
    labels: tuple[tuple[float, str], ...]  # (clip second, label from then on)
    grasp: float | None = None  # clip second the right hand takes the item
    release: float | None = None  # clip second it lets go
    end_posture: str = "standing"

    def label_at(self, t: np.ndarray) -> list[str]:
        starts = np.array([s for s, _ in self.labels])
        i = np.searchsorted(starts, np.asarray(t), side="right") - 1
        return [self.labels[max(0, k)][1] for k in np.atleast_1d(i)]


def sway(rng: np.random.Generator, times: np.ndarray) -> np.ndarray:
    """(T, 2) the body's slow weight shift on the floor (x, z): two sinusoids of
    :data:`SWAY_M` amplitude at 0.3-0.7 Hz, zero at both ends, so blends meet it still."""
    out = np.zeros((len(times), 2))
    for axis in range(2):
        for _ in range(2):
            f, phase = rng.uniform(0.3, 0.7), rng.uniform(0, 2 * math.pi)
            out[:, axis] += SWAY_M * np.sin(2 * math.pi * f * times + phase)
    fade = minimum_jerk(np.minimum(times, times[-1] - times) / 0.5)
    return out * fade[:, None]


def to_activity(
    script: Script, rng: np.random.Generator | None = None, name: str | None = None
) -> Activity:
    """Sample ``script`` at :data:`KEY_HZ` and wrap it as a one-shot clip (with the body's
    :func:`sway` drawn from ``rng`` when given)."""
    times = np.arange(int(math.ceil(script.t * KEY_HZ)) + 1) / KEY_HZ
    times[-1] = script.t
    posture = script.sample(times)
    if rng is not None:
        posture = replace(posture, root_xz=posture.root_xz + sway(rng, times))
    keys = body.pose(posture)
    clip = MotionClip(name or script.label, loop=False, times=times, keys=keys)
    return Activity(
        script.label,
        clip,
        tuple(script.labels),
        script.marks.get("grasp"),
        script.marks.get("release"),
    )


# ------------------------------------------------------------------ the activities
# Each takes the generator, the place geometry (clip frame, in front of the person)
# and whether the right hand holds the item on arrival.


TEMPO = (0.7, 0.95)  # activity durations relative to the scripts' nominal ones


def _tempo(rng: np.random.Generator) -> float:
    """How briskly this performance goes: action datasets' people move with purpose."""
    return float(rng.uniform(*TEMPO))


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _idle(script: Script, rng: np.random.Generator, seconds: float, look: np.ndarray) -> None:
    """Stand (or sit) a while, the head moving between nearby points of ``look``."""
    t = 0.0
    while t < seconds - 0.3:
        d = min(seconds - t, _u(rng, 0.8, 1.6))
        script.move(d, look=look + rng.normal(0.0, [0.3, 0.15, 0.4]))
        t += d


def take_item(rng: np.random.Generator, item: np.ndarray, lean: float = 0.1) -> Activity:
    """Reach for the item at ``item`` (clip frame), take it and bring it to the chest."""
    s = Script(standing(item + [1.0, 0.0, 0.0]), "take-item", _tempo(rng))
    s.move(_u(rng, 0.8, 1.2), right=item, lean=lean, look=item)
    s.hold(_u(rng, 0.2, 0.4)).mark("grasp")
    s.move(_u(rng, 0.7, 1.0), right=HOLD_RIGHT, lean=0.0, look=HOLD_RIGHT + [1.0, 0.3, 0.0])
    return to_activity(s, rng)


def put_item(rng: np.random.Generator, item: np.ndarray, label: str, lean: float) -> Activity:
    """Put the carried item down at ``item`` and let the hand fall back to rest."""
    start = standing(item)
    start["right"] = HOLD_RIGHT
    s = Script(start, label, _tempo(rng))
    s.move(_u(rng, 0.8, 1.2), right=item, lean=lean, look=item)
    s.mark("release").hold(_u(rng, 0.2, 0.4))
    s.move(_u(rng, 0.7, 1.0), right=body.rest_hand("right")[0], lean=0.0,
           look=np.array([2.0, 1.5, 0.0]))  # fmt: skip
    return to_activity(s, rng)


def work_at_table(rng: np.random.Generator, table_x: float, height: float) -> Activity:
    """Work with both hands on the table top in front (writing, sorting, typing)."""
    s = Script(standing((table_x, height, 0.0)), "work-at-table", _tempo(rng))
    lean = _u(rng, 0.3, 0.45)
    s.move(_u(rng, 0.8, 1.2), lean=lean, look=np.array([table_x, height, 0.0]))
    seconds = _u(rng, 2.0, 4.0)
    t = 0.0
    while t < seconds:
        d = _u(rng, 0.4, 0.8)
        right = np.array([table_x + _u(rng, -0.12, 0.08), height + 0.1, _u(rng, 0.0, 0.3)])
        left = np.array([table_x + _u(rng, -0.12, 0.08), height + 0.1, _u(rng, -0.3, 0.0)])
        s.move(d, right=right, left=left, look=0.5 * (right + left) + [0.0, -0.1, 0.0])
        t += d
    s.move(_u(rng, 0.8, 1.1), right=body.rest_hand("right")[0], left=body.rest_hand("left")[0],
           lean=0.0, look=np.array([2.0, 1.5, 0.0]))  # fmt: skip
    return to_activity(s, rng)


def cabinet(rng: np.random.Generator, front: float, handle_height: float) -> Activity:
    """Open the door of the cabinet in front (hinged on the right), look and reach in, close it."""
    hinge = np.array([front, handle_height, 0.45])
    radius = 0.45

    def handle(angle: float) -> np.ndarray:
        return hinge + radius * np.array([-math.sin(angle), 0.0, -math.cos(angle)])

    s = Script(standing(handle(0.0)), "open-cabinet", _tempo(rng))
    s.move(_u(rng, 0.8, 1.1), right=handle(0.0), look=handle(0.0))
    opened = _u(rng, 0.9, 1.1)
    for a in np.linspace(0.0, opened, 4)[1:]:  # the hand follows the door's arc
        s.move(_u(rng, 0.25, 0.35), right=handle(float(a)))
    inside = np.array([front + 0.12, handle_height + _u(rng, -0.15, 0.25), _u(rng, -0.1, 0.1)])
    s.move(_u(rng, 0.8, 1.1), left=inside, look=inside, lean=0.15)
    s.hold(_u(rng, 0.2, 0.8))
    s.move(_u(rng, 0.7, 0.9), left=body.rest_hand("left")[0], lean=0.0)
    s.hold(0.2, "close-cabinet")
    for a in np.linspace(opened, 0.0, 4)[1:]:
        s.move(_u(rng, 0.25, 0.35), right=handle(float(a)))
    s.move(_u(rng, 0.7, 1.0), right=body.rest_hand("right")[0], look=np.array([2.0, 1.5, 0.0]))
    return to_activity(s, rng)


def sit(rng: np.random.Generator, look: np.ndarray) -> Activity:
    """Sit down on the chair behind, sit a while (looking about, a gesture), stand up."""
    hip, knee = 1.45, 1.45
    height, behind = body.leg_geometry(np.array(hip), np.array(knee))
    thigh = np.array([-float(behind) + 0.3, float(height) + 0.12, 0.0])
    s = Script(standing(look), "sit-down", _tempo(rng))
    s.move(_u(rng, 0.4, 0.7), lean=0.35, hip=0.5, knee=0.5)
    s.move(_u(rng, 0.9, 1.3), lean=0.1, hip=hip, knee=knee,
           right=thigh + [0.0, 0.0, 0.18], left=thigh + [0.0, 0.0, -0.18])  # fmt: skip
    s.hold(0.1, "sit")
    seconds = _u(rng, 1.5, 3.5)
    _idle(s, rng, seconds * 0.6, look)
    hand = np.array([0.1, float(height) + 0.45, 0.25])  # a gesture while talking
    s.move(_u(rng, 0.6, 0.9), right=hand)
    s.move(_u(rng, 0.5, 0.8), right=hand + [0.05, 0.08, -0.12])
    s.move(_u(rng, 0.6, 0.9), right=thigh + [0.0, 0.0, 0.18])
    _idle(s, rng, seconds * 0.4, look)
    s.move(_u(rng, 0.5, 0.7), "stand-up", lean=0.6, hip=hip + 0.1)
    s.move(_u(rng, 1.0, 1.3), lean=0.0, hip=0.0, knee=0.05,
           right=body.rest_hand("right")[0], left=body.rest_hand("left")[0])  # fmt: skip
    s.hold(SETTLE_S)  # standing still again before the next segment blends in
    return to_activity(s, rng)


def stop(rng: np.random.Generator, look: np.ndarray, label: str) -> Activity:
    """Stop a moment on the way and look about (labelled as the walk it interrupts)."""
    start = standing(look)
    if label == CARRY:
        start["right"] = HOLD_RIGHT
    s = Script(start, label, _tempo(rng))
    _idle(s, rng, _u(rng, 0.6, 1.4), look)
    return to_activity(s, rng)


def pick_up(rng: np.random.Generator, look: np.ndarray) -> Activity:
    """Squat and bend to pick something up from the floor in front, then stand."""
    s = Script(standing(look), "pick-up", _tempo(rng))
    spot = np.array([_u(rng, 0.3, 0.45), 0.12, _u(rng, 0.0, 0.2)])
    s.move(_u(rng, 0.3, 0.5), look=spot)
    s.move(_u(rng, 1.0, 1.4), hip=1.2, knee=1.6, lean=0.55, right=spot)
    s.hold(_u(rng, 0.3, 0.6))
    s.move(_u(rng, 1.0, 1.4), hip=0.0, knee=0.05, lean=0.0, right=HOLD_RIGHT, look=look)
    s.hold(_u(rng, 0.3, 0.6))
    s.move(_u(rng, 0.6, 0.9), right=body.rest_hand("right")[0])
    s.hold(SETTLE_S)
    return to_activity(s, rng)


def wave(rng: np.random.Generator, look: np.ndarray) -> Activity:
    """Wave at the robot with the right hand (raised, side to side)."""
    s = Script(standing(look), "wave", _tempo(rng))
    up = np.array([0.15, 1.55, 0.38])
    s.move(_u(rng, 0.6, 0.8), right=up)
    for k in range(int(rng.integers(3, 6))):
        s.move(_u(rng, 0.25, 0.35), right=up + [0.0, 0.0, 0.12 if k % 2 == 0 else -0.1])
    s.move(_u(rng, 0.7, 0.9), right=body.rest_hand("right")[0])
    return to_activity(s, rng)


def point(rng: np.random.Generator, look: np.ndarray) -> Activity:
    """Point at the robot (the right arm stretched towards it) and let the arm fall."""
    s = Script(standing(look), "point", _tempo(rng))
    target = np.array([0.5, _u(rng, 1.2, 1.35), _u(rng, 0.05, 0.2)])
    s.move(_u(rng, 0.7, 1.0), right=target, look=look)
    s.hold(_u(rng, 0.6, 1.4))
    s.move(_u(rng, 0.7, 0.9), right=body.rest_hand("right")[0])
    return to_activity(s, rng)
