"""Benchmark: batched Fetch forward kinematics (configs/s at batch 1024, one thread).

``run()`` is what ``python -m bench.run foundation`` calls; ``python bench/bench_foundation_fk.py``
prints the same figures as a table. FK is elementwise numpy plus small stacked matmuls, which
numpy runs on one thread whatever the BLAS settings (measured: the same with
OPENBLAS_NUM_THREADS=1 and 2); run as a script, the BLAS thread variables are pinned to 1
anyway before numpy loads.
"""

from __future__ import annotations

import os
import sys

if __name__ == "__main__":
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import time  # noqa: E402

import numpy as np  # noqa: E402

BATCH = 1024


def run(batch: int = BATCH, repeats: int = 7, calls: int = 30) -> dict:
    """Time ``FetchRobot.fk`` on ``batch`` random in-limit configurations; best of ``repeats``."""
    from hmpo.robot import load_fetch

    robot = load_fetch()
    q = np.random.default_rng(0).uniform(robot.lower, robot.upper, size=(batch, robot.n_dof))
    for _ in range(5):  # warm caches and allocator
        robot.fk(q)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            robot.fk(q)
        best = min(best, (time.perf_counter() - start) / calls)
    return {"fk_configs_per_s": batch / best, "fk_ms_per_batch": best * 1e3}


def main() -> int:
    from bench.run import print_figures

    print_figures("foundation: forward kinematics", run())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
