"""Fixtures for hmpo's tests and for users' own tests (as ``numpy.testing`` is for numpy).

Small, deterministic stand-ins for real data, each built the way the real thing is (through
the format writers, with the real sample contract), one module per kind of thing made:

* ``samples``  -- :class:`~hmpo.testing.samples.SyntheticOcclusionDataset`, model samples
  without rendered data; the ``synthetic:N`` source of ``hmpo train`` / ``hmpo eval``
* ``datasets`` -- small raw UTKinect, Watch-n-Patch and Occlusion MoCap roots, with the
  real files' quirks (``build_utkinect``, ``build_watchnpatch``, ``build_mocap``, ...)
* ``walking``  -- a walking Kinect v2 person in ``base_link`` (``synthetic_walker``) and as
  a skeleton-only Watch-n-Patch dataset seen by the head camera (``build_dataset``)
* ``scenes``   -- ``occlusion_scene``: a fixed planning scene with the arm in the view
* ``images``   -- textured colour and smooth depth camera images

Nothing here is imported by hmpo's own code except ``samples``, which the ``synthetic:N``
source of ``hmpo.models.data`` serves; the layers contract (docs/architecture.md) keeps it
so. This package imports none of its modules, so importing one loads only what it needs.
"""
