"""The Ray executor on a local Ray instance runs the same stage code to the same bytes."""

import pytest

from hmpo.pipeline.fingerprint import product_digests
from hmpo.pipeline.runner import run_job
from hmpo.pipeline.spec import JobSpec
from hmpo.testing.walking import build_dataset

ray = pytest.importorskip("ray")


def test_ray_executor_matches_the_serial_executor(tmp_path):
    root = tmp_path / "raw"
    build_dataset(root, n_sequences=2, n_frames=10, seed=2)
    serial = JobSpec("watchnpatch", str(root), str(tmp_path / "serial"))
    assert run_job(serial, executor="serial").ok
    on_ray = JobSpec("watchnpatch", str(root), str(tmp_path / "ray"))
    job = run_job(on_ray, executor="ray", workers=2)
    assert job.ok, job.report["failures"]
    assert job.report["executor"] == "ray"
    assert not ray.is_initialized()  # the executor shut down the instance it started
    assert product_digests(on_ray.out, ignore_code=True) == product_digests(serial.out, True)
