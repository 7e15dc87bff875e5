"""The compiled per-configuration FK against the robot model's batched numpy FK."""

from __future__ import annotations

import numpy as np
import pytest

from hmpo.robot import BUILTIN_ROBOTS, load_robot
from hmpo.robot.compiled_fk import FIXED, CompiledChain


@pytest.fixture(scope="module", params=BUILTIN_ROBOTS)
def robot(request):
    return load_robot(request.param)


def test_link_poses_equal_the_numpy_fk_on_random_configurations(robot):
    rng = np.random.default_rng(7)
    q = rng.uniform(robot.lower, robot.upper, (64, robot.n_dof))
    compiled = robot.compiled_chain.frames(q)
    assert compiled.shape == (64, robot.n_links, 4, 4)
    np.testing.assert_allclose(compiled, robot.fk(q), rtol=0, atol=1e-12)
    # One configuration is a batch of one, as fk returns it.
    np.testing.assert_array_equal(robot.compiled_chain.frames(q[3]), compiled[3:4])


def test_every_moving_joint_moves_its_link(robot):
    chain = robot.compiled_chain
    base = chain.frames(robot.default_pose)[0]
    for f in np.flatnonzero(chain.jtype != FIXED):
        q = np.array(robot.default_pose, dtype=np.float64)
        q[chain.qslot[f]] += 0.1
        assert not np.allclose(chain.frames(q)[0][f], base[f]), robot.link_names[f]


def test_the_chain_is_read_from_the_description_once(robot):
    assert robot.compiled_chain is robot.compiled_chain
    rebuilt = CompiledChain.of(robot)
    np.testing.assert_array_equal(rebuilt.origin, robot.compiled_chain.origin)


def test_a_wrong_joint_vector_is_named(robot):
    with pytest.raises(ValueError, match=rf"\({robot.n_dof},\)"):
        robot.compiled_chain.frames(np.zeros(robot.n_dof + 1))
