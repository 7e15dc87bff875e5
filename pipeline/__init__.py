"""pipeline: staged, restartable jobs that augment an RGB-D action dataset with a virtual Fetch.

Stages, one unit of work = one sequence (see docs/architecture.md):

1. ``index`` (:mod:`pipeline.stage_index`): the sequence as its reader sees it.
2. ``robot`` (:mod:`pipeline.stage_robot`, :mod:`pipeline.motion`): the arm's planned reach
   tasks, never touching the person or the furniture, about half the frames occluding.
3. ``occlusion`` (:mod:`pipeline.stage_occlusion`, :mod:`pipeline.labels`): per-joint
   occlusion from the renderer; labels, confidence and future-visibility targets.
4. ``folds`` (:mod:`pipeline.stage_folds`, :mod:`pipeline.folds`): the final manifest with
   each sequence's fold of the 5-fold split.

``hmpo augment`` (:func:`pipeline.cli.main`) or :func:`pipeline.runner.run_job` runs a
:class:`pipeline.spec.JobSpec` with the ``local`` (process pool), ``serial`` or ``ray``
executor; the output is read with :mod:`manifests`.
"""
