"""pipeline: staged, restartable jobs that augment an RGB-D action dataset with a virtual Fetch.

Stages, one unit of work = one sequence (see docs/architecture.md):

1. ``index`` (:mod:`hmpo.pipeline.stage_index`): the sequence as its reader sees it.
2. ``robot`` (:mod:`hmpo.pipeline.stage_robot`, :mod:`hmpo.pipeline.motion`): the arm's planned reach
   tasks, never touching the person or the furniture, about half the frames occluding.
3. ``occlusion`` (:mod:`hmpo.pipeline.stage_occlusion`, :mod:`hmpo.labels`): per-joint
   occlusion from the renderer; labels, confidence and future-visibility targets.
4. ``folds`` (:mod:`hmpo.pipeline.stage_folds`, :mod:`hmpo.pipeline.folds`): the final manifest with
   each sequence's fold of the 5-fold split.

``hmpo augment`` (:func:`hmpo.pipeline.augment_command.main`) or :func:`hmpo.pipeline.runner.run_job` runs a
:class:`hmpo.pipeline.spec.JobSpec` with the ``local`` (process pool), ``serial`` or ``ray``
executor; the output is read with :mod:`hmpo.manifests`.
"""
