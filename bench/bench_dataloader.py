"""Benchmark: OcclusionDataset samples/s, rendered on demand vs read from pre-rendered files.

The same Dataset (every channel: colour, depth, occlusion colour, occlusion depth, skeleton;
4 history frames, 224 x 224 crops) and the same ``SAMPLES`` samples, drawn in a seeded random
order as training would, through ``DataLoader(batch_size=8, num_workers=w)`` for w = 0, 1, 2:

- ``on_demand``: raw frames decoded and the robot rendered into each crop per sample;
- ``prerendered``: the same crops written once by :func:`hmpo.loaders.dataset_prerender.prerender`
  (colour JPEG q95, depth and occlusion depth 16-bit PNG, occlusion colour PNG), read back.

Throughput counts the samples after each worker's first batch (worker start-up and the
renderer's one-off build are not throughput); best of ``REPEATS`` runs, the two modes
alternating. ``torch`` runs on
one thread (the main process does the ``num_workers=0`` work and collation).
``ratio_on_demand_to_prerendered`` is on-demand / pre-rendered samples/s at each worker
count and, under ``"best"``, best on-demand over best pre-rendered; the goal (issue 15) is
>= 1.0 at every worker count, so ``goal_met`` needs all three. ``load_average`` is the host's
1/5/15-minute load when the run starts and ends (the figures are only as quiet as the host).
``dataloader_ceiling_samples_per_s``: the same DataLoader over free samples of the same
shapes (all-zero tensors), i.e. what collation and worker-to-main transfer alone allow.
``cpu_ms_per_sample_0_workers``: CPU time per sample of the in-process loader (best of the
repeats), less sensitive than wall time to other work on a shared host.

Data: ``data/demo`` with its manifests ``data/manifests/demo`` if both exist; else the first
``AUGMENT_SEQUENCES`` sequences of ``data/demo`` (or a small demo dataset built for the
purpose) augmented in a temporary folder. ``python bench/bench_dataloader.py``
prints the table and writes ``runs/bench/dataloader.json``.
"""

from __future__ import annotations

import os
import sys

if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bench.run import load_average  # noqa: E402
from hmpo.atomic import atomic_write_text  # noqa: E402

SAMPLES = 256
BATCH = 8
WORKERS = (0, 1, 2)
REPEATS = 5
# Without data/manifests/demo, only this many sequences of data/demo are augmented (time).
AUGMENT_SEQUENCES = 2
GOAL = 1.0
OUT = Path("runs/bench/dataloader.json")
DEMO_ROOT, DEMO_MANIFESTS = Path("data/demo"), Path("data/manifests/demo")
# The temporary demo when data/demo is absent: 4 sequences x 15 s at 5 fps (300 frames).
TMP_DEMO = {"n_sequences": 4, "seconds": 15.0, "fps": 5.0, "scale": 0.25, "seed": 0}


def _product(tmp: Path) -> tuple[Path, Path, str]:
    """(raw root, manifest folder, description) of the dataset the benchmark reads."""
    from hmpo.demo.build import build_demo_dataset
    from hmpo.pipeline.runner import run_job
    from hmpo.pipeline.spec import JobSpec

    if (DEMO_ROOT / "hmpo_demo.json").is_file() and (DEMO_MANIFESTS / "info.json").is_file():
        return DEMO_ROOT.resolve(), DEMO_MANIFESTS.resolve(), "data/demo (its manifests)"
    sequences = None
    if (DEMO_ROOT / "hmpo_demo.json").is_file():
        from hmpo.loaders import get_reader

        root = DEMO_ROOT.resolve()
        sequences = get_reader("demo", root).sequence_names()[:AUGMENT_SEQUENCES]
        what = f"data/demo, its first {len(sequences)} sequences augmented into a temporary folder"
    else:
        root = build_demo_dataset(tmp / "demo", workers=2, progress=False, **TMP_DEMO)
        what = f"temporary demo dataset {TMP_DEMO}"
    out = tmp / "manifests"
    spec = JobSpec("demo", str(root), str(out))
    job = run_job(spec, executor="local", workers=2, sequences=sequences)
    if not job.ok:
        raise RuntimeError(f"augmenting the benchmark dataset failed: {job.report['failures']}")
    return root, out, what


def _throughput(dataset, picks: list[int], workers: int) -> tuple[float, float]:
    """(samples/s, main-process CPU ms per sample) after the first batch of every worker
    (start-up excluded). The CPU figure is the whole cost only with ``workers == 0``."""
    from torch.utils.data import DataLoader, Subset

    loader = DataLoader(Subset(dataset, picks), batch_size=BATCH, num_workers=workers)
    skip = max(workers, 1)
    counted, start, cpu = 0, 0.0, 0.0
    for b, batch in enumerate(loader):
        if b == skip - 1:
            start, cpu = time.perf_counter(), time.process_time()
        elif b >= skip:
            counted += len(batch["index"])
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    return counted / wall, 1e3 * cpu / counted


class _Blank:
    """Samples of the benchmark's shapes that cost nothing to make: the DataLoader's own
    ceiling (collation and, with workers, shared-memory transfer of 6.4 MB per sample)."""

    def __init__(self, like: dict, n: int) -> None:
        self.like, self.n = {k: v.shape for k, v in like.items()}, n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict:
        import torch

        return {k: torch.zeros(shape) for k, shape in self.like.items()}


def run() -> dict:
    """Measure both modes at every worker count; returns the figures (see module doc)."""
    import torch

    from hmpo.loaders.dataset import OcclusionDataset
    from hmpo.loaders.dataset_prerender import prerender

    load_start = load_average()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with tempfile.TemporaryDirectory(prefix="hmpo-bench-loader-") as tmp:
            tmp = Path(tmp)
            root, manifests, source = _product(tmp)
            on_demand = OcclusionDataset(manifests, split="all", data_root=root)
            rng = np.random.default_rng(0)
            n = min(SAMPLES, len(on_demand))
            picks = [int(i) for i in rng.permutation(len(on_demand))[:n]]
            tic = time.perf_counter()
            prerender(on_demand, tmp / "pre", colour_format="jpg", indices=picks, num_workers=2)
            prerender_s = time.perf_counter() - tic
            files = OcclusionDataset(manifests, split="all", prerendered_dir=tmp / "pre")
            disk = sum(p.stat().st_size for p in (tmp / "pre").rglob("*") if p.is_file())
            modes = {"on_demand": on_demand, "prerendered": files}
            rates: dict[str, dict[str, float]] = {mode: {} for mode in modes}
            cpu_ms = dict.fromkeys(modes, float("inf"))
            for workers in WORKERS:
                best = dict.fromkeys(modes, 0.0)
                # Modes alternate within each repeat so that both see the same host load.
                for _ in range(REPEATS):
                    for mode, dataset in modes.items():
                        rate, cpu = _throughput(dataset, picks, workers)
                        best[mode] = max(best[mode], rate)
                        if workers == 0:
                            cpu_ms[mode] = min(cpu_ms[mode], cpu)
                for mode in modes:
                    rates[mode][str(workers)] = round(best[mode], 2)
            blank = _Blank(on_demand[picks[0]], n)
            ceiling = {
                str(w): round(max(_throughput(blank, list(range(n)), w)[0] for _ in range(2)), 2)
                for w in WORKERS
            }
            camera = on_demand.colour_camera
            image = f"{camera.width}x{camera.height}"
    finally:
        torch.set_num_threads(threads)
    ratio = {
        w: round(rates["on_demand"][w] / rates["prerendered"][w], 3) for w in rates["on_demand"]
    }
    ratio["best"] = round(max(rates["on_demand"].values()) / max(rates["prerendered"].values()), 3)
    return {
        "samples_per_s": rates,
        "ratio_on_demand_to_prerendered": ratio,
        "dataloader_ceiling_samples_per_s": ceiling,
        "cpu_ms_per_sample_0_workers": {m: round(v, 2) for m, v in cpu_ms.items()},
        "goal_ratio": GOAL,
        "goal_met": all(ratio[str(w)] >= GOAL for w in WORKERS),
        "dataset_source": source,
        "image_size": image,
        "samples": n,
        "order": "seeded random permutation (training order)",
        "batch_size": BATCH,
        "history": on_demand.history,
        "crop": on_demand.crop,
        "channels": list(on_demand.channels),
        "repeats": REPEATS,
        "prerendered_format": "colour JPEG q95, occlusion colour PNG, depths 16-bit PNG (mm)",
        "prerendered_bytes_per_sample": round(disk / n),
        "prerender_seconds": round(prerender_s, 2),
        "cpus": os.cpu_count(),
        "load_average": {"start": load_start, "end": load_average()},
    }


def format_table(figures: dict) -> str:
    rates, ratio = figures["samples_per_s"], figures["ratio_on_demand_to_prerendered"]
    lines = [
        f"OcclusionDataset throughput, {figures['samples']} samples, {figures['image_size']} "
        f"frames, H={figures['history']}, {figures['crop']}x{figures['crop']}, all channels",
        f"{'workers':>8} {'on-demand/s':>12} {'prerendered/s':>14} {'ratio':>7} {'ceiling/s':>10}",
    ]
    ceiling = figures["dataloader_ceiling_samples_per_s"]
    for w in rates["on_demand"]:
        lines.append(
            f"{w:>8} {rates['on_demand'][w]:>12.1f} {rates['prerendered'][w]:>14.1f} "
            f"{ratio[w]:>7.2f} {ceiling[w]:>10.1f}"
        )
    cpu = figures["cpu_ms_per_sample_0_workers"]
    lines.append(
        f"CPU per sample, 0 workers: on-demand {cpu['on_demand']:.1f} ms, "
        f"prerendered {cpu['prerendered']:.1f} ms"
    )
    met = "met" if figures["goal_met"] else "NOT met"
    lines.append(
        f"on-demand / prerendered at every worker count >= {GOAL}: {met} "
        f"(best over best {ratio['best']:.2f})"
    )
    load = figures["load_average"]
    lines.append(f"host load (1/5/15 min): start {load['start']}, end {load['end']}")
    return "\n".join(lines)


def main() -> int:
    figures = run()
    print(format_table(figures))
    atomic_write_text(OUT, json.dumps(figures, indent=2, sort_keys=True) + "\n")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
