"""Restartable and deterministic: skip, redo, force, worker counts, result order, SIGKILL."""

import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from hmpo.loaders.formats.watchnpatch import WatchNPatchWriter
from hmpo.manifests.layout import manifest_path, sidecar_path
from hmpo.pipeline import runner
from hmpo.pipeline.executors import SerialExecutor
from hmpo.pipeline.fingerprint import product_digests
from hmpo.pipeline.motion import MotionParams
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec
from hmpo.testing.walking import (
    CLASSES,
    SMALL_COLOUR,
    SMALL_DEPTH,
    build_dataset,
    walking_sequence,
)

REPO = Path(__file__).resolve().parents[1]
STAGES = ("index", "robot", "occlusion", "folds")


def product_hashes(out: Path) -> dict[str, str]:
    """Digests of the product; the recorded source-code hashes are left out because other
    people may edit the planner or renderer while the suite runs."""
    return product_digests(out, ignore_code=True)


def statuses(job, stage):
    return {r.sequence: r.status for r in job.results[stage]}


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    root = tmp_path_factory.mktemp("raw")
    names = build_dataset(root, n_sequences=3, n_frames=15, seed=7)
    return root, names


def test_rerun_skips_every_unit_and_keeps_the_files(raw, tmp_path):
    root, names = raw
    spec = JobSpec("watchnpatch", str(root), str(tmp_path / "out"))
    run_job(spec, executor="serial")
    before = product_hashes(Path(spec.out))
    mtimes = {p: p.stat().st_mtime_ns for p in Path(spec.out).rglob("*.parquet")}
    job = run_job(spec, executor="serial")
    for stage in ("index", "robot", "occlusion", "folds"):
        assert set(statuses(job, stage).values()) == {"skipped"}
    assert product_hashes(Path(spec.out)) == before
    assert {p: p.stat().st_mtime_ns for p in Path(spec.out).rglob("*.parquet")} == mtimes
    job = run_job(replace(spec, force=True), executor="serial")
    assert set(statuses(job, "robot").values()) == {"done"}
    assert product_hashes(Path(spec.out)) == before


def test_changed_input_redoes_that_unit_and_its_descendants_only(tmp_path):
    root = tmp_path / "raw"
    names = build_dataset(root, n_sequences=3, n_frames=15, seed=8)
    spec = JobSpec("watchnpatch", str(root), str(tmp_path / "out"))
    run_job(spec, executor="serial")
    # Re-film one sequence: new skeletons in its body.mat.
    writer = WatchNPatchWriter(root, SMALL_COLOUR, SMALL_DEPTH)
    scene, folder = names[1].split("/")
    writer.write_sequence(scene, folder, walking_sequence(names[1], 15, seed=999), None, None)
    writer.finish({"office": CLASSES}, {"office": []})
    job = run_job(spec, executor="serial")
    for stage in ("index", "robot", "occlusion", "folds"):
        got = statuses(job, stage)
        assert got[names[1]] == "done", stage
        assert got[names[0]] == got[names[2]] == "skipped", stage


def test_changed_parameters_redo_the_stages_that_use_them(raw, tmp_path):
    root, _ = raw
    spec = JobSpec("watchnpatch", str(root), str(tmp_path / "out"))
    first = run_job(spec, executor="serial")
    job = run_job(replace(spec, motion=MotionParams(occluded_share=0.3)), executor="serial")
    assert set(statuses(job, "index").values()) == {"skipped"}
    assert set(statuses(job, "robot").values()) == {"done"}
    # Later stages are keyed on the robot manifests' contents: redone where those changed.
    changed = {
        a.sequence
        for a, b in zip(first.results["robot"], job.results["robot"], strict=True)
        if a.output_sha256 != b.output_sha256
    }
    assert changed
    for stage in ("occlusion", "folds"):
        assert {s for s, v in statuses(job, stage).items() if v == "done"} == changed


def test_half_written_states_are_redone(raw, tmp_path):
    root, names = raw
    out = tmp_path / "out"
    spec = JobSpec("watchnpatch", str(root), str(out))
    run_job(spec, executor="serial")
    reference = product_hashes(out)
    # A kill between the Parquet and its sidecar, a corrupt Parquet, a leftover temporary.
    sidecar_path(out, "robot", names[0]).unlink()
    manifest_path(out, "occlusion", names[1]).write_bytes(b"half a file")
    (out / "folds" / ".x.parquet.123.tmp").write_bytes(b"left behind")
    job = run_job(spec, executor="serial")
    assert statuses(job, "robot")[names[0]] == "done"
    assert statuses(job, "occlusion")[names[1]] == "done"
    assert statuses(job, "robot")[names[1]] == "skipped"
    assert not (out / "folds" / ".x.parquet.123.tmp").exists()
    assert product_hashes(out) == reference


def test_same_seed_same_bytes_for_1_and_2_workers(raw, tmp_path):
    root, _ = raw
    outs = []
    for workers in (1, 2):
        spec = JobSpec("watchnpatch", str(root), str(tmp_path / f"w{workers}"), seed=11)
        assert run_job(spec, executor="local", workers=workers).ok
        outs.append(product_hashes(Path(spec.out)))
    assert outs[0] == outs[1]
    other = JobSpec("watchnpatch", str(root), str(tmp_path / "seed12"), seed=12)
    run_job(other, executor="serial")
    robot = [k for k in outs[0] if k.startswith("robot/") and k.endswith(".parquet")]
    assert any(product_hashes(Path(other.out))[k] != outs[0][k] for k in robot)


class ReversedExecutor(SerialExecutor):
    """Finishes units in the opposite order."""

    def run(self, tasks):
        return reversed(list(super().run(list(tasks)[::-1])))


def test_result_order_does_not_change_the_product(raw, tmp_path, monkeypatch):
    root, _ = raw
    a = JobSpec("watchnpatch", str(root), str(tmp_path / "a"))
    run_job(a, executor="serial")
    monkeypatch.setattr(runner, "make_executor", lambda *args: ReversedExecutor())
    b = JobSpec("watchnpatch", str(root), str(tmp_path / "b"))
    run_job(b, executor="serial")
    assert product_hashes(Path(a.out)) == product_hashes(Path(b.out))


def _augment(root: Path, out: Path) -> list[str]:
    return [
        sys.executable, "-m", "hmpo.pipeline.augment_command", "--dataset", "watchnpatch", "--root", str(root),
        "--out", str(out), "--workers", "2", "--no-progress",
    ]  # fmt: skip


def _committed(out: Path, names: list[str]) -> int:
    return sum(sidecar_path(out, s, n).exists() for s in STAGES for n in names)


def test_sigkill_at_random_moments_then_resume_matches_an_uninterrupted_run(tmp_path):
    root = tmp_path / "raw"
    names = build_dataset(root, n_sequences=4, n_frames=15, seed=9)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    reference = tmp_path / "reference"
    subprocess.run(_augment(root, reference), check=True, env=env, capture_output=True)
    out = tmp_path / "killed"
    total = len(STAGES) * len(names)
    rng = random.Random(20240601)
    kills, partial = 0, 0
    while kills < 5:
        # A random moment of the remaining work: a random delay after 1-3 more units are
        # committed (start-up time varies too much for a plain timer), while the other worker
        # is busy with its own unit.
        target = min(total - 1, _committed(out, names) + rng.randint(1, 3))
        delay = rng.uniform(0.0, 0.15)
        job = subprocess.Popen(
            _augment(root, out), env=env, start_new_session=True,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        while job.poll() is None and _committed(out, names) < target:
            time.sleep(0.01)
        time.sleep(delay)
        if job.poll() is not None:
            continue
        # The whole job: the runner and its pool workers.
        os.killpg(job.pid, signal.SIGKILL)
        job.wait()
        kills += 1
        partial += 0 < _committed(out, names) < total
    resumed = subprocess.run(_augment(root, out), env=env, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert partial >= 2, "too few kills landed in the middle of the work"
    assert not list(out.rglob("*.tmp"))
    assert product_hashes(out) == product_hashes(reference)


def test_partial_runs_and_a_second_job_on_one_folder(raw, tmp_path):
    root, names = raw
    out = tmp_path / "out"
    spec = JobSpec("watchnpatch", str(root), str(out))
    run_job(spec, executor="serial")
    assert (out / "info.json").exists()
    job = run_job(spec, executor="serial", until="robot")
    assert list(job.results) == ["index", "robot"]
    # Only a run that finishes the folds stage leaves an info.json (the product's index).
    assert not (out / "info.json").exists()
    with runner.job_lock(out), pytest.raises(runner.JobLocked, match="in use"):
        run_job(spec, executor="serial")
    assert run_job(spec, executor="serial").ok and (out / "info.json").exists()
