"""planner: occlusion-aware trajectory optimisation for the Fetch arm (paper section 5).

Modules, one job each:

* ``config``      -- :class:`PlannerConfig` (weights, radii, switches; ``.baseline()``)
* ``trajectory``  -- waypoint trajectories (matrix Q), cubic Hermite, spline sample maps
* ``geometry``    -- exact SAT box-box penetration and segment-box distance (numba)
* ``arm_model``   -- :class:`ArmModel`: box FK/Jacobians read from ``hmpo.robot``'s model
* ``human``       -- predictions, capsules with confidence radii, recorded motion
* ``costs``       -- smoothness, static collision, human collision, limit terms
* ``occlusion_cost`` -- smooth visible share a(q, t) and its cost; exact line-of-sight test
* ``solver``      -- projected, smoothness-preconditioned L-BFGS
* ``optimizer``   -- :class:`Objective`, :class:`Planner`, :class:`Replanner` (ITOMP loop)
* ``checks``      -- dense certified collision/limit check of an executed trajectory
* ``scenes``      -- seeded scene generator (tables, bookshelf, human, reach task)
* ``simulate``    -- closed-loop episodes against a scene's true human
* ``plots``       -- top view, joint-space view, visible share figures

Typical use::

    from hmpo.robot import load_fetch
    from hmpo.planner.arm_model import ArmModel
    from hmpo.planner.scenes import make_scene
    from hmpo.testing.walking import synthetic_walker  # a stand-in person
    from hmpo.planner.simulate import run_episode

    model = ArmModel(load_fetch())
    scene = make_scene(0, 0, model, *synthetic_walker())
    episode = run_episode(scene, model)  # plan, replan every 0.5 s, certify
"""
