"""Indexing speed of the dataset readers (skeletons and labels, no images).

``run()`` writes a UTKinect fixture of >= 10,000 frames (joints files with ~2 %
duplicate lines, and actionLabel.txt) and Watch-n-Patch ``body.mat`` files, then
times ``read_all()`` on fresh readers (best of ``repeats``). Run as a script to
print a table::

    .venv/bin/python bench/bench_foundation_index.py

``python -m bench.run foundation`` calls ``run()`` with the defaults.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hmpo.loaders.formats.utkinect import UTKinectReader, UTKinectWriter, joints_file  # noqa: E402
from hmpo.loaders.formats.watchnpatch import WatchNPatchReader, WatchNPatchWriter  # noqa: E402
from hmpo.loaders.formats.watchnpatch_body import read_body_scipy  # noqa: E402
from hmpo.loaders.sequence import TRACKED, Sequence  # noqa: E402
from hmpo.skeletons import KINECT_V1, KINECT_V2  # noqa: E402

ACTIONS = [
    "walk",
    "sitDown",
    "standUp",
    "pickUp",
    "carry",
    "throw",
    "push",
    "pull",
    "waveHands",
    "clapHands",
]


def _sequence(n_joints: int, frames: np.ndarray, labels: list, seed: int) -> Sequence:
    rng = np.random.default_rng(seed)
    t = len(frames)
    skeleton = rng.uniform(-0.8, 0.8, (t, n_joints, 3)) + [0.0, 0.0, 2.5]
    return Sequence(
        "bench",
        "bench",
        "bench",
        frames,
        frames / 30.0,
        [None] * t,
        [None] * t,
        skeleton,
        np.full((t, n_joints), TRACKED, np.int8),
        labels,
    )


def _write_utkinect(root: Path, n_sequences: int, frames_each: int) -> None:
    writer = UTKinectWriter(root)
    for k in range(n_sequences):
        name = f"s{k + 1:02d}_e01"
        frames = 100 + 2 * np.arange(frames_each)
        labels = [ACTIONS[i * len(ACTIONS) // frames_each] for i in range(frames_each)]
        writer.write_sequence(name, _sequence(KINECT_V1.n_joints, frames, labels, k))
        path = root / joints_file(name)
        lines = path.read_text().splitlines()
        # Every 50th frame repeated, with irregular spacing, as in the real files.
        out = [
            line + ("  \n" + line.replace(" ", "  ", 3) if i % 50 == 7 else "")
            for i, line in enumerate(lines)
        ]
        path.write_text("\n".join(out) + "\n\n")
    writer.finish()


def _write_watchnpatch(root: Path, n_sequences: int, frames_each: int, full: bool) -> None:
    writer = WatchNPatchWriter(root, full_untracked_slots=full)
    for k in range(n_sequences):
        frames = np.arange(1, frames_each + 1)
        labels = [None] * frames_each
        seq = _sequence(KINECT_V2.n_joints, frames, labels, k)
        writer.write_sequence("office", f"data_00-00-{k:02d}", seq, None, None)
    writer.finish({"office": ["walking"]})


def _best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def run(
    tmpdir: Path | None = None,
    utkinect_frames: int = 10_000,
    watchnpatch_frames: int = 1_000,
    watchnpatch_full_frames: int = 200,
    repeats: int = 3,
) -> dict:
    """Write the fixtures under ``tmpdir`` (a temporary folder if None) and time indexing."""
    if tmpdir is None:
        with tempfile.TemporaryDirectory() as tmp:
            return run(
                Path(tmp), utkinect_frames, watchnpatch_frames, watchnpatch_full_frames, repeats
            )
    tmpdir = Path(tmpdir)
    n_seq = max(1, utkinect_frames // 1000)
    _write_utkinect(tmpdir / "utkinect", n_seq, -(-utkinect_frames // n_seq))

    def index_utkinect() -> None:
        index_utkinect.frames = sum(
            s.n_frames for s in UTKinectReader(tmpdir / "utkinect").read_all()
        )

    utk_s = _best(index_utkinect, repeats)
    result = {
        "index_frames_per_s": index_utkinect.frames / utk_s,
        "utkinect_frames": index_utkinect.frames,
        "utkinect_seconds": utk_s,
    }

    for key, frames, full in (
        ("watchnpatch", watchnpatch_frames, False),
        ("watchnpatch_full_slots", watchnpatch_full_frames, True),
    ):
        if frames <= 0:
            continue
        root = tmpdir / key
        _write_watchnpatch(root, 2, max(1, frames // 2), full)
        reader = WatchNPatchReader(root)
        n = sum(s.n_frames for s in reader.read_all())
        fast = _best(lambda: WatchNPatchReader(root).read_all(), repeats)  # noqa: B023
        bodies = sorted(root.glob("office/*/body.mat"))
        slow = _best(lambda: [read_body_scipy(p, p.name) for p in bodies], 1)  # noqa: B023
        result[f"{key}_frames"] = n
        result[f"{key}_frames_per_s"] = n / fast
        result[f"{key}_scipy_loadmat_frames_per_s"] = n / slow
    return result


def main() -> int:
    from bench.run import print_figures

    print_figures("foundation: reader indexing", run())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
