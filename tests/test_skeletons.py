import pytest

from hmpo.skeletons import JOINT_SETS, KINECT_V1, KINECT_V2, OCCLUSION_MOCAP, get_joint_set


def test_occluded_thresholds_follow_the_paper_fraction():
    assert KINECT_V1.occluded_threshold == 18
    assert KINECT_V2.occluded_threshold == 22
    assert OCCLUSION_MOCAP.occluded_threshold == 14


@pytest.mark.parametrize("joint_set", list(JOINT_SETS.values()), ids=list(JOINT_SETS))
def test_bones_form_one_tree_over_all_joints(joint_set):
    n = joint_set.n_joints
    assert len(joint_set.bones) == n - 1
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for a, b in joint_set.bones:
        ra, rb = find(a), find(b)
        assert ra != rb, f"cycle through bone {a}-{b}"
        parent[ra] = rb
    assert len({find(i) for i in range(n)}) == 1


def test_kinect_v2_shares_v1_indices_4_to_19():
    for i in range(4, 20):
        assert KINECT_V2.joints[i] == KINECT_V1.joints[i]
        assert KINECT_V2.kinect_v1_names[i] == KINECT_V1.joints[i]
    assert KINECT_V2.kinect_v1_names[KINECT_V2.index("SpineShoulder")] == "ShoulderCenter"
    assert KINECT_V2.kinect_v1_names[KINECT_V2.index("SpineBase")] == "HipCenter"


def test_hand_joints():
    assert [KINECT_V1.joints[i] for i in KINECT_V1.hand_joints] == ["HandLeft", "HandRight"]
    assert set(KINECT_V2.joints[i] for i in KINECT_V2.hand_joints) == {
        "HandLeft", "HandRight", "HandTipLeft", "HandTipRight", "ThumbLeft", "ThumbRight"
    }  # fmt: skip
    assert [OCCLUSION_MOCAP.joints[i] for i in OCCLUSION_MOCAP.hand_joints] == [
        "wrist_left",
        "wrist_right",
    ]


def test_mapped_names_are_kinect_v1_joints():
    for joint_set in JOINT_SETS.values():
        for name in joint_set.kinect_v1_names:
            assert name is None or name in KINECT_V1.joints


def test_unknown_joint_set_is_a_clear_error():
    with pytest.raises(KeyError, match="unknown joint set"):
        get_joint_set("kinect_v3")
