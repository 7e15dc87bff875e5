"""Collision boxes and render meshes of the Fetch, built from the real mesh files."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.robot import ARM_LINKS, FetchRobot, load_fetch
from hmpo.robot.collision import collision_vertices, fit_obb, link_obbs
from hmpo.robot.meshes import MAX_FACES, get_render_meshes


@pytest.fixture(scope="module")
def robot() -> FetchRobot:
    return load_fetch()


def test_boxes_contain_collision_vertices_tightly(robot):
    poses, half = robot.link_boxes
    assert poses.shape == (len(robot.box_link_names), 4, 4) and half.shape[1] == 3
    assert len(robot.box_link_names) == 19 and "head_camera_link" not in robot.box_link_names
    for name, pose, h in zip(robot.box_link_names, poses, half, strict=True):
        R = pose[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0)
        local = (collision_vertices(robot, name) - pose[:3, 3]) @ R
        assert np.all(np.abs(local) <= h + 1e-9), name
        # Tight: every face of the box touches the mesh.
        np.testing.assert_allclose(local.max(axis=0), h, atol=1e-9)
        np.testing.assert_allclose(local.min(axis=0), -h, atol=1e-9)
        assert np.prod(h) > 0


def test_box_fit_is_deterministic_and_not_looser_than_aabb(robot):
    pts = collision_vertices(robot, "shoulder_pan_link")
    a, b = fit_obb(pts), fit_obb(pts)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    aabb = np.prod(pts.max(axis=0) - pts.min(axis=0))
    assert np.prod(2 * a[1]) < 0.95 * aabb  # a real oriented box here, clearly tighter
    # The round torso: the minimum-volume box is a spun sliver tighter; the link-aligned box
    # wins under the documented 5 % slack, and loses without it.
    torso = collision_vertices(robot, "torso_lift_link")
    pose, half = fit_obb(torso)
    np.testing.assert_array_equal(pose[:3, :3], np.eye(3))
    strict_pose, strict_half = fit_obb(torso, aligned_slack=1.0)
    assert not np.allclose(strict_pose[:3, :3], np.eye(3))
    assert np.prod(strict_half) < np.prod(half) <= 1.05 * np.prod(strict_half)


def test_box_cache_round_trips_exactly(robot, tmp_path):
    fitted = link_obbs(robot, cache_dir=tmp_path, use_cache=False)
    written = link_obbs(robot, cache_dir=tmp_path)
    (entry,) = (tmp_path / "robot").glob("link-boxes-*.json")
    stamp = entry.stat().st_mtime_ns
    read = link_obbs(robot, cache_dir=tmp_path)
    assert entry.stat().st_mtime_ns == stamp  # served from the cache, not rewritten
    for boxes in (written, read):
        assert boxes.link_names == fitted.link_names
        np.testing.assert_array_equal(boxes.pose_in_link, fitted.pose_in_link)
        np.testing.assert_array_equal(boxes.half_extents, fitted.half_extents)
    entry.write_text("{not json")
    np.testing.assert_array_equal(
        link_obbs(robot, cache_dir=tmp_path).half_extents, fitted.half_extents
    )


def test_boxes_world_follow_fk_and_arm_split(robot):
    q = np.random.default_rng(3).uniform(robot.lower, robot.upper, size=(6, robot.n_dof))
    centers, rots, half = robot.boxes_world(q)
    L = len(robot.box_link_names)
    assert centers.shape == (6, L, 3) and rots.shape == (6, L, 3, 3) and half.shape == (L, 3)
    T = robot.fk(q)
    poses, _ = robot.link_boxes
    for j, name in enumerate(robot.box_link_names):
        world = T[:, robot.link_index(name)] @ poses[j]
        np.testing.assert_allclose(centers[:, j], world[:, :3, 3], atol=1e-12)
        np.testing.assert_allclose(rots[:, j], world[:, :3, :3], atol=1e-12)
    arm = [n for n, m in zip(robot.box_link_names, robot.arm_box_mask, strict=True) if m]
    assert set(arm) == set(ARM_LINKS)
    body = [n for n, m in zip(robot.box_link_names, robot.arm_box_mask, strict=True) if not m]
    assert "base_link" in body and "head_tilt_link" in body and "torso_lift_link" in body
    # Moving only the arm leaves body boxes where they were.
    q2 = q.copy()
    q2[:, robot.arm_joint_indices] = 0.0
    c2, _, _ = robot.boxes_world(q2)
    np.testing.assert_array_equal(c2[:, ~robot.arm_box_mask], centers[:, ~robot.arm_box_mask])


def test_render_mesh_cache_is_deterministic_and_hits(robot, tmp_path):
    first = get_render_meshes(robot, simplified=True, cache_dir=tmp_path / "a")
    other = get_render_meshes(robot, simplified=True, cache_dir=tmp_path / "b")
    again = get_render_meshes(robot, simplified=True, cache_dir=tmp_path / "a")
    assert not first.from_cache and not other.from_cache and again.from_cache
    assert first.path.read_bytes() == other.path.read_bytes()
    assert first.path.name == other.path.name and first.key == again.key
    assert [p.name for p in first.path.parent.iterdir()] == [first.path.name]  # no temp files
    for a, b in zip(first.meshes, again.meshes, strict=True):
        np.testing.assert_array_equal(a.vertices, b.vertices)
        np.testing.assert_array_equal(a.faces, b.faces)
    # A corrupt entry is rebuilt, not trusted.
    first.path.write_bytes(b"garbage")
    rebuilt = get_render_meshes(robot, simplified=True, cache_dir=tmp_path / "a")
    assert not rebuilt.from_cache and rebuilt.path.read_bytes() == other.path.read_bytes()


def test_render_meshes_low_poly_and_faithful(robot, tmp_path, monkeypatch):
    import trimesh

    monkeypatch.setenv("HMPO_CACHE", str(tmp_path))
    fresh = FetchRobot()
    low = fresh.render_meshes()
    full = fresh.render_meshes(simplified=False)
    assert fresh.render_meshes() is low  # memoised on the instance
    assert any((tmp_path / "robot").glob("render-meshes-lowpoly-*.bin"))
    visual = [n for n in robot.link_names if robot.description.links[n].visuals]
    assert [m.link for m in low] == visual == [m.link for m in full]
    n_low = sum(len(m.faces) for m in low)
    n_full = sum(len(m.faces) for m in full)
    assert 5_000 < n_low < 15_000 and n_full > 110_000
    for lo, hi in zip(low, full, strict=True):
        assert lo.link_index == robot.link_index(lo.link)
        assert lo.vertices.dtype == np.float32 and lo.faces.dtype == np.int32
        assert lo.vertices.shape[1] == 3 and lo.faces.shape[1] == 3
        assert 0 <= lo.faces.min() and lo.faces.max() < len(lo.vertices)
        assert len(lo.faces) <= min(MAX_FACES, len(hi.faces))
        assert np.all((lo.color >= 0) & (lo.color <= 1)) and lo.color.shape == (3,)
        ref = trimesh.Trimesh(hi.vertices, hi.faces, process=False)
        _, dist, _ = trimesh.proximity.closest_point(ref, lo.vertices.astype(np.float64))
        assert dist.max() < 0.006, lo.link
        if lo.link in ARM_LINKS:
            np.testing.assert_allclose(lo.vertices.min(0), hi.vertices.min(0), atol=2e-3)
            np.testing.assert_allclose(lo.vertices.max(0), hi.vertices.max(0), atol=2e-3)
    colors = {m.link: m for m in low}
    np.testing.assert_allclose(colors["head_tilt_link"].color, [0.086, 0.506, 0.767], atol=1e-6)
    # White URDF material: the colour comes from the texture, the URDF colour stays white.
    np.testing.assert_array_equal(colors["wrist_roll_link"].urdf_color, [1, 1, 1])
    assert colors["wrist_roll_link"].color[2] > colors["wrist_roll_link"].color[0] + 0.3
    # Fingers carry a visual origin offset (y = +-0.101425): vertices are in the link frame.
    for name, dy in (("r_gripper_finger_link", 0.101425), ("l_gripper_finger_link", -0.101425)):
        geom = robot.description.links[name].visuals[0]
        raw = trimesh.load(geom.filename, force="mesh", process=False)
        assert len(raw.faces) == len(colors[name].faces)  # small enough to keep as is
        np.testing.assert_allclose(colors[name].vertices, raw.vertices + [0, dy, 0], atol=1e-7)
