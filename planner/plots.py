"""Figures of planned motions: top view, joint space over time, visible share a(t).

All functions draw with matplotlib's Agg backend into a PNG and return its path.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hmpo.atomic import atomic_save_figure  # noqa: E402

from .arm_model import ArmModel  # noqa: E402
from .scenes import Scene  # noqa: E402
from .simulate import Episode, gripper_position  # noqa: E402


def _footprint(ax, boxes, names) -> None:
    for c, R, h, name in zip(
        boxes.centers, boxes.rotations, boxes.half_extents, names, strict=True
    ):
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * h[:2]
        xy = corners @ R[:2, :2].T + c[:2]
        colour = "#8c6d46" if name == "table" else "#4f6d8c"
        ax.fill(xy[:, 0], xy[:, 1], color=colour, alpha=0.35, lw=0)
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1)
        ax.text(c[0], c[1], f"{name}\n{2 * h[2]:.2f} m", ha="center", va="center", fontsize=7)


def top_view(
    scene: Scene, model: ArmModel, episodes: dict[str, Episode], path: str | Path, n_human: int = 7
) -> Path:
    """Obstacles, human capsules at a few times (colour = time) and gripper paths, from above."""
    fig, ax = plt.subplots(figsize=(7, 6.5))
    _footprint(ax, scene.obstacles, scene.obstacle_names)
    ax.add_patch(plt.Circle((0, 0), 0.28, color="0.6", alpha=0.5))
    ax.text(0, 0, "Fetch", ha="center", va="center", fontsize=8)
    cmap = plt.get_cmap("viridis")
    times = np.linspace(0, scene.duration, n_human)
    bones = np.asarray(scene.human.bones)
    for k, t in enumerate(times):
        j = scene.human.at(np.array([t]))[0]
        colour = cmap(k / max(n_human - 1, 1))
        for a, b in bones:
            ax.plot([j[a, 0], j[b, 0]], [j[a, 1], j[b, 1]], color=colour, lw=5, alpha=0.35,
                    solid_capstyle="round")  # fmt: skip
        ax.text(j[3, 0], j[3, 1], f"{t:.1f}s", fontsize=7, color=colour)
    styles = ["-", "--", ":"]
    for (label, ep), ls in zip(episodes.items(), styles, strict=False):
        t = np.linspace(0, scene.duration, 200)
        g = gripper_position(model, scene.reference, ep.trajectory.at(t)[0])
        ax.plot(g[:, 0], g[:, 1], ls, color="crimson", lw=2, label=f"gripper: {label}")
    ax.plot(*scene.start_xyz[:2], "o", color="k", label="start")
    ax.plot(*scene.goal_xyz[:2], "*", color="k", ms=12, label="goal")
    cam = scene.camera_pose
    ax.arrow(cam[0, 3], cam[1, 3], 0.4 * cam[0, 2], 0.4 * cam[1, 2], width=0.01, color="k")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, scene.duration))
    fig.colorbar(sm, ax=ax, label="human time (s)", shrink=0.7)
    ax.set_aspect("equal")
    ax.set_xlabel("x forward (m)")
    ax.set_ylabel("y left (m)")
    ax.set_title(f"Scene {scene.seed}/{scene.index}: top view (arrow: head camera)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def joint_view(scene: Scene, model: ArmModel, episode: Episode, path: str | Path) -> Path:
    """Joint angles over time with limits and waypoints, and the arm's clearance to the true
    human's capsules over time (the human axis of this joint-space view)."""
    from .checks import _min_distances

    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True, height_ratios=(3, 1.3))
    t = np.linspace(0, scene.duration, 400)
    q, _ = episode.trajectory.at(t)
    names = [model.robot.joint_names[i].replace("_joint", "") for i in model.planning_joints]
    colours = plt.get_cmap("tab10")
    for m in range(q.shape[1]):
        ax.plot(t, q[:, m], color=colours(m), label=names[m])
        ax.axhline(model.lower[m], color=colours(m), lw=0.6, ls=":")
        ax.axhline(model.upper[m], color=colours(m), lw=0.6, ls=":")
    tr = episode.trajectory
    ax.plot(tr.times, tr.positions, ".", color="k", ms=2)
    for p in episode.plans[1:]:
        ax.axvline(p.trajectory.t_start, color="0.7", lw=0.8)
    ax.set_ylabel("joint angle (rad)")
    ax.legend(fontsize=7, ncol=4, loc="upper center")
    ax.set_title("Joint space (dots: waypoints, grey: replans, dotted: limits)")
    poses = model.box_poses(q, scene.reference)
    j = scene.human.at(t)
    bones = np.asarray(scene.human.bones)
    seg = np.ascontiguousarray(np.stack([j[:, bones[:, 0]], j[:, bones[:, 1]]], axis=2))
    ds, dh = np.empty(len(t)), np.empty(len(t))
    allowed = np.ones((len(model.box_half), len(scene.obstacles)), dtype=np.bool_)
    ob = scene.obstacles
    _min_distances(
        poses.centers, poses.rotations, model.box_half, ob.centers, ob.rotations,
        ob.half_extents, allowed, seg, 0.0, ds, dh,
    )  # fmt: skip
    ax2.plot(t, dh, color="crimson", label="to human bone axes")
    ax2.plot(t, ds, color="#8c6d46", label="to static boxes (SAT bound)")
    ax2.axhline(0.08, color="crimson", ls=":", lw=0.8, label="true body radius")
    ax2.set_ylim(bottom=0)
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("clearance (m)")
    ax2.legend(fontsize=7)
    return _save(fig, path)


def occlusion_view(
    times: np.ndarray, shares: dict[str, np.ndarray], path: str | Path, title: str = ""
) -> Path:
    """Visible share a(t) of the human's joints for several planners."""
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for label, a in shares.items():
        ax.plot(times, a, lw=2, label=f"{label} (mean {np.mean(a):.2f})")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("visible share a(t)")
    ax.set_title(title or "Share of the person's joints the arm leaves visible")
    ax.legend()
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    fig.tight_layout()
    path = atomic_save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path
