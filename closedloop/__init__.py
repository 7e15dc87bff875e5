"""closedloop: the paper's final experiment, the whole loop measured against the true person.

Every 0.5 s the head camera's view is rendered with the arm where it is (over the dataset
frame), a trained predictor reads the recent window, the planner replans with the prediction
and its confidences, the arm executes; distances and collisions are measured against the
recorded skeleton. Modules, one job each:

* ``tasks``      -- seeded tasks: a sequence stretch of a held-out fold and a planning scene
* ``perception`` -- the head camera over a task and the predictors behind ``perceive``
* ``configs``    -- the planner x predictor configurations compared
* ``metrics``    -- collision, separation, time to goal, detour, occlusion, error, latency
* ``run``        -- ``plan_eval``: every configuration on the same tasks
* ``report``     -- results.json, table.md, claims.md and the figures
* ``trace``      -- each task's episodes as replayed by ``hmpo view --plan-eval``
* ``plan_eval_command`` -- ``hmpo plan-eval``
"""
