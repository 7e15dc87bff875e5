"""Robots from spec files: the built-in PR2 and Panda against yourdfpy and pybullet, the Fetch
spec against the Fetch constants, and specs that are wrong failing on the field at fault."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest
import yourdfpy

from hmpo.robot import (
    ARM_JOINT_NAMES,
    ARM_LINKS,
    CAMERA_LINK,
    JOINT_NAMES,
    TUCKED_ARM,
    RobotModel,
    SpecError,
    load_fetch,
    load_robot,
    load_spec,
)
from hmpo.robot.description import expand_xacro, resolve_package_uri
from hmpo.robot.spec import builtin_spec_text
from hmpo.testing.robots import assert_fk_matches_pybullet

ROBOTS = ("pr2", "panda")


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request) -> RobotModel:
    return load_robot(request.param)


def _configs(robot: RobotModel, n: int = 12, seed: int = 7) -> np.ndarray:
    return np.random.default_rng(seed).uniform(robot.lower, robot.upper, size=(n, robot.n_dof))


def test_fetch_spec_is_the_fetch():
    fetch = load_fetch()
    assert load_robot("fetch") is fetch and fetch.name == "fetch"
    assert fetch.joint_names == JOINT_NAMES and fetch.chain_joint_names == ARM_JOINT_NAMES
    assert fetch.camera_link == CAMERA_LINK and fetch.end_effector == "gripper_link"
    assert set(fetch.planner_links) == set(ARM_LINKS) and fetch.held == {}
    np.testing.assert_array_equal(fetch.default_pose[fetch.arm_joint_indices], TUCKED_ARM)
    # The names the rest of hmpo imports, as they always were (they are read from the spec).
    assert TUCKED_ARM == (1.32, 1.40, -0.2, 1.72, 0.0, 1.66, 0.0) and CAMERA_LINK == (
        "head_camera_link"
    )
    assert JOINT_NAMES[:3] == ("torso_lift_joint", "head_pan_joint", "head_tilt_joint")
    assert ARM_JOINT_NAMES == JOINT_NAMES[3:] and len(ARM_LINKS) == 10
    # The demo manifests record this hash: the spec-built Fetch is byte for byte the old merge.
    assert fetch.description_hash == (
        "255ea9c9646fba7c04116ae043d524826b6026e4e897257e3428fbb21bd23c3a"
    )


def test_builtin_robots_shape(robot):
    assert load_robot(robot.name) is robot
    assert robot.n_dof == len(robot.joint_names) == len(robot.lower)
    assert [robot.joint_names[i] for i in robot.arm_joint_indices] == list(robot.chain_joint_names)
    q = robot.default_pose
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    T = robot.fk(_configs(robot))
    assert T.shape == (12, robot.n_links, 4, 4)
    R = T[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)  # fmt: skip
    # The camera: an optical frame (right-handed) where the spec puts it.
    cam = robot.camera_pose(q)[0]
    np.testing.assert_allclose(np.cross(cam[:3, 0], cam[:3, 1]), cam[:3, 2], atol=1e-12)
    assert robot.arm_box_mask.sum() == len(robot.planner_links)
    assert robot.arm_reach() is not None and robot.description_hash


def test_pr2_holds_left_arm_tucked_and_looks_through_its_head():
    pr2 = load_robot("pr2")
    assert "l_shoulder_pan_joint" not in pr2.joint_names
    assert pr2.held["l_shoulder_lift_joint"] == 1.248526
    # The held arm does not move whatever q: its links stay where the spec put them.
    slot = pr2.link_index("l_gripper_palm_link")
    T = pr2.fk(_configs(pr2))[:, slot]
    q = pr2.default_pose.copy()
    q[0] = 0.0
    moved_torso = T[:, 2, 3] - pr2.fk(q)[0, slot, 2, 3]
    np.testing.assert_allclose(moved_torso, _configs(pr2)[:, 0], atol=1e-12)
    # The head camera looks forward (base +x) at pan = tilt = 0 and pans with the head.
    q = np.zeros(pr2.n_dof)
    q[pr2.arm_joint_indices] = pr2.default_pose[pr2.arm_joint_indices]
    np.testing.assert_allclose(pr2.camera_pose(q)[0, :3, 2], [1, 0, 0], atol=1e-9)
    q[1] = 0.5
    np.testing.assert_allclose(pr2.camera_pose(q)[0, :3, 2], [np.cos(0.5), np.sin(0.5), 0],
                               atol=1e-9)  # fmt: skip


def _free_share(robot: RobotModel, n: int = 60) -> float:
    """The share of random in-limit arm configurations whose boxes touch no body box."""
    from hmpo.planner.arm_model import ArmModel
    from hmpo.planner.geometry import box_box

    model = ArmModel(robot)
    reference = robot.default_pose
    allowed = model.body_allowed
    q = np.random.default_rng(3).uniform(model.lower, model.upper, (n, model.n_plan))
    poses = model.box_poses(q, reference)
    body = model.body_boxes(reference)
    free = 0
    for s in range(n):
        free += not any(
            allowed[b, o] and box_box(
                poses.centers[s, b], poses.rotations[s, b], model.box_half[b],
                body[0][o], body[1][o], body[2][o],
            )[0] > 0
            for b in range(len(model.box_half)) for o in range(len(body[2]))
        )  # fmt: skip
    return free / n


def test_allowed_contacts_free_the_pr2s_right_arm_beside_its_tucked_left_hand(tmp_path):
    pr2 = load_robot("pr2")
    from hmpo.planner.arm_model import ArmModel

    model = ArmModel(pr2)
    pair = (
        model.box_names.index("r_shoulder_pan_link"),
        model.body_box_names.index("l_gripper_palm_link"),
    )
    others = model.box_names.index("r_forearm_link"), pair[1]
    assert not model.body_allowed[pair] and model.body_allowed[others]
    # Without the spec's pairs the shoulder's box swallows the tucked hand in every pose.
    strict = _spec_file(tmp_path, "pr2", (r"^allowed_contacts = \[\n(    \[.*\],\n)*\]\n", ""))
    assert _free_share(RobotModel(load_spec(strict))) == 0.0
    assert _free_share(pr2) > 0.3


def test_panda_camera_is_a_fixed_mount_looking_at_the_workspace():
    panda = load_robot("panda")
    cams = panda.camera_pose(_configs(panda))
    np.testing.assert_array_equal(cams, np.broadcast_to(cams[0], cams.shape))
    np.testing.assert_allclose(cams[0, :3, 3], [-0.3, -0.35, 1.05])
    forward = np.array([2.2, 0.25, 0.83]) - cams[0, :3, 3]
    np.testing.assert_allclose(cams[0, :3, 2], forward / np.linalg.norm(forward), atol=1e-12)
    assert cams[0, 2, 1] < 0  # image y points down (against +z)
    assert panda.held == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}


def _reference_urdf(robot: RobotModel) -> yourdfpy.URDF:
    """The description as its files give it (expanded, not merged or re-rooted)."""
    desc = robot.description
    (path,) = desc.files
    text = expand_xacro(path, desc.package_root)
    import io

    return yourdfpy.URDF.load(
        io.StringIO(text),
        filename_handler=lambda fn: resolve_package_uri(fn, desc.package_root),
        load_meshes=False,
        build_collision_scene_graph=False,
        build_scene_graph=True,
    )


def test_fk_matches_yourdfpy(robot):
    ref = _reference_urdf(robot)
    configs = _configs(robot)
    T = robot.fk(configs)
    root = robot.description.root
    for q, Tq in zip(configs, T, strict=True):
        cfg = {n: robot.held[n] for n in ref.actuated_joint_names if n in robot.held}
        cfg.update({n: q[i] for i, n in enumerate(robot.joint_names)})
        ref.update_cfg(cfg)
        for k, name in enumerate(robot.link_names):
            np.testing.assert_allclose(ref.get_transform(name, root), Tq[k], atol=1e-6)
        cam = ref.get_transform(robot.camera_link, root) @ robot.camera_offset()
        np.testing.assert_allclose(robot.camera_pose(q)[0], cam, atol=1e-6)


def test_fk_matches_pybullet(robot):
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(robot.urdf_path), useFixedBase=True, physicsClientId=client)
        # The held joints are fixed in the resolved URDF: only the joint vector moves.
        movable = [
            i for i in range(pb.getNumJoints(body, physicsClientId=client))
            if pb.getJointInfo(body, i, physicsClientId=client)[2] != pb.JOINT_FIXED
        ]  # fmt: skip
        assert sorted(movable) == sorted(robot.pybullet_joint_indices(body, client).tolist())
        assert_fk_matches_pybullet(robot, body, client, _configs(robot), atol=1e-6)
    finally:
        pb.disconnect(client)


def test_jacobian_matches_finite_differences(robot):
    configs = _configs(robot, 4)
    J = robot.jacobian(configs, joints="all")
    slot = robot.link_index(robot.end_effector)
    h = 1e-6
    for i in range(robot.n_dof):
        dq = np.zeros(robot.n_dof)
        dq[i] = h
        diff = robot.fk(configs + dq)[:, slot, :3, 3] - robot.fk(configs - dq)[:, slot, :3, 3]
        np.testing.assert_allclose(J[:, :3, i], diff / (2 * h), atol=1e-7)


# ----------------------------------------------------------------------------- wrong specs
def _spec_file(tmp_path: Path, robot: str, *edits: tuple[str, str]) -> Path:
    text = builtin_spec_text(robot)
    for pattern, replacement in edits:
        text, n = re.subn(pattern, replacement, text, count=1, flags=re.M)
        assert n == 1, pattern
    path = tmp_path / "robots" / f"{robot}.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text)
    return path


def _fails(path: Path, field: str, words: str) -> SpecError:
    with pytest.raises(SpecError) as info:
        RobotModel(load_spec(path))
    message = str(info.value)
    assert message.startswith(f"{path}: {field}: "), message
    assert words in message, message
    return info.value


def test_wrong_camera_link_names_the_field(tmp_path):
    path = _spec_file(
        tmp_path, "pr2", (r'^link = "wide_stereo_optical_frame"', 'link = "head_cam"')
    )
    error = _fails(path, "camera.link", "no link 'head_cam' in pr2.urdf.xacro (links: ")
    assert "wide_stereo_optical_frame" in str(error)  # the links it could have been


def test_wrong_chain_names_the_field(tmp_path):
    unknown = _spec_file(
        tmp_path, "panda", (r'^chain = \[\n    "panda_joint1"', 'chain = [\n"elbow"')
    )
    _fails(unknown, "joints.chain", "'elbow' is not in joints.moving")
    # Joints of the vector that are not one serial path: the shoulder after the wrist.
    shuffled = _spec_file(
        tmp_path, "panda", (r'^chain = \[\n    "panda_joint1", "panda_joint2"',
                            'chain = [\n"panda_joint2", "panda_joint1"'),
    )  # fmt: skip
    _fails(shuffled, "joints.chain", "'panda_joint1' is not below 'panda_joint2'")
    moving = _spec_file(
        tmp_path, "panda", (r'^moving = \[\n    "panda_joint1"', 'moving = ["joint0"')
    )
    _fails(moving, "joints.moving", "no joint 'joint0' in panda_arm_hand.urdf.xacro")


def test_other_wrong_fields_are_named(tmp_path):
    typo = _spec_file(tmp_path, "panda", (r"^\[render\]", "[render]\ndetial = 'low'"))
    with pytest.raises(SpecError, match=r"render\.detial: unknown field"):
        load_spec(typo)
    loose = _spec_file(tmp_path, "panda", (r"^panda_finger_joint1 = 0.04.*$", ""))
    _fails(loose, "joints.held", "neither moving nor held: panda_finger_joint1")
    wide = _spec_file(
        tmp_path, "panda", (r"^panda_finger_joint1 = 0.04", "panda_finger_joint1 = 0.5")
    )
    _fails(wide, "joints.held.panda_finger_joint1", "outside 'panda_finger_joint1''s limits")
    unset = _spec_file(tmp_path, "panda", (r"^panda_joint4 = .*$", ""))
    _fails(unset, "joints.default.panda_joint4", "outside its limits")
    static = _spec_file(
        tmp_path, "panda", (r'^    "panda_link7", "panda_link8", ', '    "panda_link7", ')
    )
    _fails(static, "links.planner", "'panda_link8' moves with joints.chain")
    coarse = _spec_file(tmp_path, "panda", (r"^cell_m = 0.008", "cell_m = 0.5"))
    with pytest.raises(SpecError, match=r"panda\.toml: render\.cell_m: must be a length"):
        load_spec(coarse)
    no_camera = _spec_file(tmp_path, "panda", (r"^mount = .*$", ""))
    with pytest.raises(SpecError, match=r"panda\.toml: camera: give exactly one"):
        load_spec(no_camera)
    with pytest.raises(SpecError, match="not a built-in robot"):
        load_spec("kuka")
    nowhere = _spec_file(tmp_path, "pr2", (r'"l_gripper_\*"', '"l_grip_*"'))
    _fails(nowhere, "links.allowed_contacts", "['r_shoulder_pan_link', 'l_grip_*'] matches no")
    single = _spec_file(tmp_path, "pr2", (r'\["r_shoulder_pan_link", "l_forearm_link"\]', '"x"'))
    with pytest.raises(SpecError, match=r"links\.allowed_contacts: must be a list of \[link"):
        load_spec(single)


# ----------------------------------------------------------------------------- rendering
def _compare(layer, ref, robot):
    # pybullet draws a link without a <visual> by its collision shape (the Panda's
    # panda_link8 cylinder); the robot has nothing to draw there, so those pixels are left out.
    bare = [i for i, n in enumerate(robot.link_names) if not robot.description.links[n].visuals]
    drawn_bare = np.isin(ref.link_id, bare) & ref.mask
    a, b = layer.mask & ~drawn_bare, ref.mask & ~drawn_bare
    iou = (a & b).sum() / max((a | b).sum(), 1)
    both = a & b
    err = np.abs(layer.depth[both].astype(np.float64) - ref.depth[both])
    labels = (layer.link_id[both] == ref.link_id[both]).mean() if both.any() else 1.0
    return iou, err, labels


def test_renderer_matches_tinyrenderer(robot):
    from hmpo.camera import UTKINECT_COLOUR
    from hmpo.renderers import RobotRenderer, TinyRendererReference, sample_arm_in_view

    fast = RobotRenderer(robot=robot, detail=robot.render_detail).warmup()
    reference = TinyRendererReference(robot)
    try:
        for q in sample_arm_in_view(robot, UTKINECT_COLOUR, 4, seed=11):
            ref = reference.render_layer(q, UTKINECT_COLOUR)
            assert ref.mask.sum() > 200
            iou, err, labels = _compare(fast.render_layer(q, UTKINECT_COLOUR), ref, robot)
            assert iou >= 0.98, iou
            assert np.median(err) < 0.001 and np.percentile(err, 99) < 0.01
            assert labels >= 0.99
    finally:
        reference.close()


def test_the_specs_render_cell_sets_the_fine_meshes():
    from hmpo.renderers.robot_adapter import FINE_CELL_M, fine_cell_m, robot_parts

    panda = load_robot("panda")
    assert fine_cell_m(panda) == 0.008 and fine_cell_m(load_fetch()) == FINE_CELL_M
    coarse = sum(len(p.faces) for p in robot_parts(panda, "fine"))
    full = sum(len(p.faces) for p in robot_parts(panda, "full"))
    assert coarse < 0.4 * full


def test_render_meshes_are_cached_per_robot(robot, tmp_path):
    from hmpo.robot.meshes import get_render_meshes

    first = get_render_meshes(robot, simplified=True, cache_dir=tmp_path)
    again = get_render_meshes(robot, simplified=True, cache_dir=tmp_path)
    fetch = get_render_meshes(load_fetch(), simplified=True, cache_dir=tmp_path)
    assert not first.from_cache and again.from_cache and first.key != fetch.key
    assert [m.link for m in first.meshes] == [
        n for n in robot.link_names if robot.description.links[n].visuals
    ]
    for m in first.meshes:
        assert m.link_index == robot.link_index(m.link) and len(m.faces) > 0


def test_planner_kernels_read_the_model(robot):
    from hmpo.planner.arm_model import ArmModel

    model = ArmModel(robot)
    assert model.n_plan == len(robot.chain_joint_names)
    configs = _configs(robot, 8)
    reference = robot.default_pose
    poses = model.box_poses(configs[:, robot.arm_joint_indices], reference)
    full = model.full(configs[:, robot.arm_joint_indices], reference)
    centers, rotations, _ = robot.boxes_world(full)
    arm = robot.arm_box_mask
    np.testing.assert_allclose(poses.centers, centers[:, arm], atol=1e-9)
    np.testing.assert_allclose(poses.rotations, rotations[:, arm], atol=1e-9)
    # The camera keep-out and the other boxes stay put for the planner.
    bc, _, bh = model.body_boxes(reference)
    assert len(bc) == (~arm).sum() + 1
    np.testing.assert_allclose(bc[-1], robot.camera_pose(reference)[0, :3, 3])


def test_arm_ik_reaches_targets_of_the_chain(robot):
    from hmpo.robot import beyond_reach, solve_arm_ik

    configs = _configs(robot, 4, seed=3)
    slot = robot.link_index(robot.end_effector)
    for k, target in enumerate(robot.fk(configs)[:, slot, :3, 3]):
        result = solve_arm_ik(robot, robot.default_pose, target, seed=k)
        assert result.converged, result
        reached = robot.fk(result.q)[0, slot, :3, 3]
        np.testing.assert_allclose(reached, target, atol=1e-4)
        # Only the chain moved.
        others = np.setdiff1d(np.arange(robot.n_dof), robot.arm_joint_indices)
        np.testing.assert_array_equal(result.q[others], robot.default_pose[others])
    assert beyond_reach(robot, robot.default_pose, np.array([5.0, 0.0, 1.0]))


def test_a_spec_file_by_path(tmp_path):
    path = _spec_file(tmp_path, "panda")
    mine = load_robot(path)
    assert load_robot(str(path)) is mine and mine is not load_robot("panda")
    assert mine.description_hash == load_robot("panda").description_hash
    assert mine.spec_hash == load_robot("panda").spec_hash
