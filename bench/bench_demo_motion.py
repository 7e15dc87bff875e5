"""Benchmark: how the demo dataset's people move, against real Kinect recordings.

``run()`` uses the demo dataset at ``data/demo`` when it is a complete build with the
builder's defaults, otherwise builds it there first (``dataset_source`` says which), reads
it through the ``demo`` reader and reports :func:`hmpo.loaders.motion.motion_statistics`:
``zero_velocity_cm_by_horizon`` (0.5-3 s), ``joint_speed_median`` / ``_p90``,
``root_speed_median`` / ``_p90`` and ``moving_share``. ``reference`` holds the real
recordings' figures (``hmpo.reference.REAL_MOTION``) and ``comparison`` each figure's
ratio to them and whether it lies within the goal band (0.7x-1.4x); ``within_band`` is
whether all do. ``python -m bench.run demo_motion`` writes ``runs/bench/demo_motion.json``;
run as a script it prints the table::

    .venv/bin/python bench/bench_demo_motion.py
"""

from __future__ import annotations

import sys
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def run() -> dict:
    """The demo dataset's motion figures, the real recordings' and their ratios."""
    from hmpo.demo.build import DEFAULT_ROOT, MARKER, build_demo_dataset
    from hmpo.loaders import get_reader
    from hmpo.loaders.motion import compare_motion, motion_statistics
    from hmpo.reference import REAL_MOTION

    def marker() -> bytes | None:
        path = DEFAULT_ROOT / MARKER
        return path.read_bytes() if path.is_file() else None

    source, before = f"demo dataset at {DEFAULT_ROOT}", marker()
    build_demo_dataset(DEFAULT_ROOT, progress=False)  # returns at once when up to date
    if marker() != before:
        source += " (built by this benchmark: absent or out of date)"
    stats = motion_statistics(get_reader("demo", DEFAULT_ROOT).read_all())
    comparison = compare_motion(stats, REAL_MOTION)
    return stats.figures() | {
        "dataset_source": source,
        "reference": REAL_MOTION,
        "comparison": comparison,
        "within_band": all(row["within_band"] for row in comparison.values()),
    }


def main() -> int:
    from bench.run import print_figures

    print_figures("demo_motion", run())
    return 0


if __name__ == "__main__":
    sys.exit(main())
