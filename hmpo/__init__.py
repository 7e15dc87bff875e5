"""hmpo: human motion prediction in occluded environments for safe motion planning.

The package ``hmpo`` holds what every stage shares: the Fetch robot model
(``hmpo.robot``), cameras (``hmpo.camera``), skeleton definitions
(``hmpo.skeletons``), the embedded demo dataset (``hmpo.demo``) and the
``hmpo`` command line. See docs/architecture.md for the data flow.
"""

__version__ = "0.1.0"
