"""Augmentation pipeline: throughput, manifest size vs rendered PNGs, occluded share.

``run()`` uses the demo dataset at ``data/demo`` when it holds a demo build, otherwise it
builds one (the demo builder's defaults: 10 sequences x 60 s at 5 fps, 480x270) in a
temporary folder; ``dataset_source`` says which. Then:

- ``frames_per_s_{1,2}_worker(s)``: dataset frames per second of a full run (all four
  stages, ``--force``, local executor), each frame giving two rows (original, augmented);
  ``deterministic_across_workers``: both runs wrote byte-identical manifests (source-code
  hashes in the JSON files aside).
- ``manifest_bytes_per_frame``: the product (final manifests + info.json) per frame;
  ``augmentation_bytes_per_frame`` counts only the columns the augmentation adds (joint
  angles, occlusion, labels, targets, fold), not the copied skeleton, paths and times.
- ``png_bytes_per_frame``: the same augmented frames rendered and stored as PNGs (colour
  8-bit RGB + depth 16-bit millimetres, OpenCV defaults), mean over sampled frames;
  ``storage_ratio`` = png / manifest.
- ``native_png_bytes_per_frame``: the PNGs of a short demo sequence built at the real
  Watch-n-Patch resolution (1920x1080 colour, 512x424 depth), and ``native_storage_ratio``
  against the same manifest bytes per frame (manifests do not grow with the image size).

Throughput depends on the machine's load; both runs are on the same machine, one after
the other. ``load_average`` is the host's 1/5/15-minute load when the runs start and end;
``cpu_seconds_{1_worker,2_workers}`` is the CPU time of each run, its pool workers included
(less sensitive than wall time to other work on a shared host), and ``stage_seconds_*`` the
wall time of each stage.

Run as a script to print the table and write ``runs/bench/augment.json``::

    .venv/bin/python bench/bench_augment.py
"""

from __future__ import annotations

import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import pyarrow as pa  # noqa: E402

from bench.run import load_average  # noqa: E402
from hmpo.loaders import get_reader  # noqa: E402
from hmpo.manifests import INFO_FILE, ManifestInfo, read_manifest, table_bytes  # noqa: E402
from hmpo.pipeline.fingerprint import product_digests  # noqa: E402
from hmpo.pipeline.runner import run_job  # noqa: E402
from hmpo.pipeline.spec import JobSpec  # noqa: E402

DEMO_ROOT = Path("data/demo")
AUGMENTATION_COLUMNS = (
    "augmented", "robot_q", "joint_state", "n_occluded", "action_kind", "label", "confidence",
    "future_visibility", "fold",
)  # fmt: skip


def _dataset(tmp: Path) -> tuple[Path, str]:
    from hmpo.demo.build import MARKER, build_demo_dataset

    if (DEMO_ROOT / MARKER).is_file():
        return DEMO_ROOT, f"demo dataset at {DEMO_ROOT}"
    root = tmp / "demo"
    build_demo_dataset(root, workers=2, progress=False)
    return root, "demo dataset generated with the demo builder's defaults (data/demo absent)"


def _manifest_bytes(out: Path, with_info: bool = True) -> tuple[int, int, int]:
    """(product bytes, augmentation-only bytes, frames) of a finished manifest folder."""
    info = ManifestInfo.load(out)
    product = (out / INFO_FILE).stat().st_size if with_info else 0
    product += sum((out / s.files["folds"].path).stat().st_size for s in info.sequences)
    augmentation = 0
    for s in info.sequences:
        table = read_manifest(out, sequences=[s.name])
        augmentation += len(table_bytes(table.select(list(AUGMENTATION_COLUMNS))))
    return product, augmentation, info.counts["frames"]


def _png_bytes(root: Path, out: Path, n: int) -> tuple[float, float]:
    """Mean PNG bytes (colour, depth) of ``n`` augmented frames spread over the product."""
    from hmpo.renderers import RobotRenderer
    from hmpo.renderers.compositing import depth_to_u16

    reader = get_reader(ManifestInfo.load(out).dataset, root)
    table = read_manifest(out, columns=["augmented", "colour_path", "depth_path", "robot_q"])
    table = table.filter(table.column("augmented"))
    pick = np.linspace(0, table.num_rows - 1, min(n, table.num_rows)).round().astype(int)
    renderer = RobotRenderer().warmup()
    colour, depth = [], []
    for row in table.take(pa.array(pick)).to_pylist():
        frame = renderer.render_frame(
            np.asarray(row["robot_q"], dtype=np.float64),
            reader.load_colour(row["colour_path"]),
            reader.load_depth(row["depth_path"]),
            reader.colour_camera,
            reader.depth_camera,
            reader.depth_to_colour,
        )
        bgr = cv2.cvtColor(frame.colour, cv2.COLOR_RGB2BGR)
        colour.append(len(cv2.imencode(".png", bgr)[1]))
        depth.append(len(cv2.imencode(".png", depth_to_u16(frame.depth))[1]))
    return float(np.mean(colour)), float(np.mean(depth))


def _native_png(tmp: Path, png_frames: int) -> tuple[float, str]:
    """Mean PNG bytes per augmented frame at the real Watch-n-Patch resolution."""
    from hmpo.demo.build import build_demo_dataset

    root = tmp / "demo_native"
    build_demo_dataset(root, n_sequences=1, seconds=6.0, scale=1.0, workers=1, progress=False)
    out = tmp / "manifests_native"
    run_job(JobSpec("demo", str(root), str(out)), executor="serial")
    colour, depth = _png_bytes(root, out, png_frames)
    camera = get_reader("demo", root).colour_camera
    return colour + depth, f"{camera.width}x{camera.height}"


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the job's pool workers: the
    pool is shut down, hence joined, before ``run_job`` returns)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def run(png_frames: int = 60, workers: tuple[int, ...] = (1, 2)) -> dict:
    """Benchmark figures (see the module docstring)."""
    with tempfile.TemporaryDirectory(prefix="hmpo-bench-augment-") as tmp_name:
        tmp = Path(tmp_name)
        root, source = _dataset(tmp)
        figures: dict = {"dataset_source": source}
        load_start = load_average()
        hashes = []
        for n in workers:
            out = tmp / f"manifests_{n}"
            spec = JobSpec("demo", str(root), str(out), force=True)
            cpu = _cpu_seconds()
            tic = time.perf_counter()
            job = run_job(spec, executor="local", workers=n)
            seconds = time.perf_counter() - tic
            cpu = _cpu_seconds() - cpu
            if not job.ok:
                raise RuntimeError(f"augment failed: {job.report['failures']}")
            frames = job.report["counts"]["frames"]
            key = f"{n}_worker" if n == 1 else f"{n}_workers"
            figures[f"frames_per_s_{key}"] = frames / seconds
            figures[f"seconds_{key}"] = seconds
            figures[f"cpu_seconds_{key}"] = cpu
            figures[f"stage_seconds_{key}"] = {
                s: v["seconds"] for s, v in job.report["stages"].items()
            }
            hashes.append(product_digests(out, ignore_code=True))
        figures["load_average"] = {"start": load_start, "end": load_average()}
        figures["deterministic_across_workers"] = all(h == hashes[0] for h in hashes)
        counts = job.report["counts"]
        product, augmentation, frames = _manifest_bytes(out)
        colour, depth = _png_bytes(root, out, png_frames)
        camera = get_reader("demo", root).colour_camera
        png = colour + depth
        figures.update(
            {
                "frames": frames,
                "image_size": f"{camera.width}x{camera.height}",
                "occluded_share": counts["occluded_share"],
                "occluded_label_share": counts["occluded_label_share"],
                "manifest_bytes_per_frame": product / frames,
                "augmentation_bytes_per_frame": augmentation / frames,
                "png_colour_bytes_per_frame": colour,
                "png_depth_bytes_per_frame": depth,
                "png_bytes_per_frame": png,
                "storage_ratio": png / (product / frames),
                "storage_ratio_augmentation_only": png / (augmentation / frames),
            }
        )
        # The manifests do not depend on the image size; the PNGs do.
        native, size = _native_png(tmp, min(png_frames, 30))
        figures.update(
            {
                "native_image_size": size,
                "native_png_bytes_per_frame": native,
                "native_storage_ratio": native / (product / frames),
            }
        )
    return figures


def main() -> int:
    from bench.run import run_group

    run_group("augment")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
