"""hmpo.viewer: ``hmpo view``, an augmented dataset or a closed-loop episode in Rerun.

Rerun (rerun.io) is the viewer LeRobot's ``lerobot-dataset-viz`` uses; it is an optional
extra (``pip install 'hmpo[viz]'``), imported only when a view is recorded. Modules:

* ``rerun_sdk``    -- the import of the SDK, with the one-line install hint when it is missing
* ``scene``        -- what both views draw: the robot's low-poly meshes posed at joint angles,
  skeletons coloured by joint state, time columns
* ``dataset_view`` -- one sequence of a manifest folder: raw and rendered images, mask, keypoints,
  the robot, person and head camera in ``base_link``, joint angles and labels over time
* ``episode_view`` -- one task of a plan-eval run (:mod:`hmpo.closedloop.trace`): each
  configuration's arm, the recorded person, the predictions the planner received
* ``cli``          -- ``hmpo view``: write an ``.rrd``, spawn the viewer or serve the web viewer
"""
