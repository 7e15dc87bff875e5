"""Benchmark: building the embedded demo dataset at its default size, from scratch.

``run()`` builds 10 sequences x 60 s x 5 fps (3000 frames, 480x270 colour and
128x106 depth) with 2 workers into a temporary folder and reports the wall
time, the bytes on disk and the frame count. The target is under 2 minutes on
2 cores and under 150 MB. ``python -m bench.run foundation`` calls it; run as a
script it prints a table::

    .venv/bin/python bench/bench_foundation_demo.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def run(n_sequences: int = 10, seconds: float = 60.0, workers: int = 2) -> dict:
    """Build the demo dataset once into a temporary folder; time, size and frame count."""
    from hmpo.demo.build import build_demo_dataset, dataset_bytes
    from hmpo.loaders import get_reader

    with tempfile.TemporaryDirectory(prefix="hmpo-bench-demo-") as tmp:
        root = Path(tmp) / "demo"
        start = time.perf_counter()
        build_demo_dataset(root, n_sequences, seconds, workers=workers, progress=False)
        elapsed = time.perf_counter() - start
        reader = get_reader("demo", root)
        frames = sum(reader.read_sequence(name).n_frames for name in reader.sequence_names())
        return {"demo_build_s": elapsed, "demo_bytes": dataset_bytes(root), "demo_frames": frames}


def main() -> int:
    from bench.run import print_figures

    print_figures("foundation: demo dataset build", run())
    return 0


if __name__ == "__main__":
    sys.exit(main())
