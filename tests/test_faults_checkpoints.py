"""Faults in training checkpoints: a bad file is named and skipped for the epoch before it.

Truncated, empty, random-bytes and bit-flipped checkpoints, a kill between a save's two
renames, a pickled object, checkpoints of an older hmpo, and a real resume after each.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch

from hmpo.models.checkpoint import (
    CHECKPOINT,
    PREVIOUS,
    find_checkpoint,
    load_checkpoint,
    save_checkpoint,
    sha_path,
)
from hmpo.models.config import load_config
from hmpo.models.train import train_run

WEIGHTS = torch.arange(4096, dtype=torch.float32)


UNREADABLE = "unreadable by torch.load(weights_only=True)"


class NotAllowed:
    """An arbitrary object: unpickling it could run code, so weights_only refuses it."""


def save_epochs(run, epochs=2):
    for epoch in range(1, epochs + 1):
        save_checkpoint(run / CHECKPOINT, {"epoch": epoch, "model": {"w": WEIGHTS * epoch}})
    return run / CHECKPOINT


def flip_a_weight_bit(path):
    data = bytearray(path.read_bytes())
    at = bytes(data).find((WEIGHTS * 2).numpy().tobytes())
    assert at > 0
    data[at + 4 * 2000 + 1] ^= 0x10  # one mantissa bit of one weight
    path.write_bytes(bytes(data))


def truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def empty(path):
    path.write_bytes(b"")


def random_bytes(path):
    size = path.stat().st_size
    path.write_bytes(np.random.default_rng(0).integers(0, 256, size, dtype=np.uint8).tobytes())


def loaded(path):
    warnings = []
    payload = load_checkpoint(path, warn=warnings.append)
    return payload, warnings


def test_each_checkpoint_has_its_sha256_beside_it(tmp_path):
    path = save_epochs(tmp_path)
    for name, epoch in ((CHECKPOINT, 2), (PREVIOUS, 1)):
        file = tmp_path / name
        digest = hashlib.sha256(file.read_bytes()).hexdigest()
        assert sha_path(file).read_text() == f"{digest}  {name}\n"  # sha256sum -c reads it
        assert torch.load(file, weights_only=True)["epoch"] == epoch
    payload, warnings = loaded(path)
    assert payload["epoch"] == 2 and warnings == []
    assert {p.name for p in tmp_path.iterdir()} == {
        CHECKPOINT, CHECKPOINT + ".sha256", PREVIOUS, PREVIOUS + ".sha256",
    }  # fmt: skip


@pytest.mark.parametrize(
    ("fault", "problem"),
    [
        (truncate, "sha256 mismatch"),
        (empty, "empty (0 bytes)"),
        (random_bytes, "sha256 mismatch"),
        (flip_a_weight_bit, "sha256 mismatch"),
    ],
)
def test_a_bad_latest_checkpoint_falls_back_to_the_previous_epoch(tmp_path, fault, problem):
    path = save_epochs(tmp_path)
    fault(path)
    payload, [warning] = loaded(path)
    assert payload["epoch"] == 1 and torch.equal(payload["model"]["w"], WEIGHTS)
    assert f"{CHECKPOINT}: {problem}" in warning
    assert warning.endswith(f"using {PREVIOUS} (epoch 1)") and "\n" not in warning


def test_a_flipped_bit_was_silent_without_the_sha256(tmp_path):
    path = save_epochs(tmp_path)
    flip_a_weight_bit(path)
    raw = torch.load(path, weights_only=True)  # torch alone reads the damaged weights
    assert raw["epoch"] == 2 and not torch.equal(raw["model"]["w"], WEIGHTS * 2)


def test_no_good_checkpoint_is_none_with_both_named(tmp_path):
    path = save_epochs(tmp_path)
    truncate(path)
    random_bytes(tmp_path / PREVIOUS)
    payload, [warning] = loaded(path)
    assert payload is None
    assert f"{CHECKPOINT}: sha256 mismatch" in warning and f"{PREVIOUS}: sha256 mismatch" in warning
    assert warning.endswith("no good checkpoint left")


def test_a_kill_between_the_renames_of_a_save_keeps_the_previous_epoch(tmp_path):
    path = save_epochs(tmp_path)
    path.unlink()  # its .sha256 is there: the state after renaming the good file aside
    payload, [warning] = loaded(path)
    assert payload["epoch"] == 1 and f"{CHECKPOINT}: missing" in warning


def test_a_pickled_object_is_refused_even_with_a_matching_sha256(tmp_path):
    path = save_epochs(tmp_path)
    torch.save({"epoch": 3, "model": {}, "extra": NotAllowed()}, path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    sha_path(path).write_text(f"{digest}  {CHECKPOINT}\n")
    payload, [warning] = loaded(path)  # weights_only=True: nothing is unpickled
    assert payload["epoch"] == 1 and f"{CHECKPOINT}: {UNREADABLE} (UnpicklingError)" in warning


def test_an_older_checkpoint_without_sha256_is_read_and_a_bad_one_named(tmp_path):
    path = tmp_path / CHECKPOINT
    torch.save({"epoch": 4, "model": {"w": WEIGHTS}}, path)  # as hmpo wrote it before
    payload, warnings = loaded(path)
    assert payload["epoch"] == 4 and warnings == []
    random_bytes(path)
    found = find_checkpoint(path)
    assert found.payload is None and len(found.problems) == 1
    assert found.problems[0].startswith(f"{CHECKPOINT}: {UNREADABLE} (UnpicklingError)")
    # The next save does not keep an unverified file as the previous epoch.
    save_checkpoint(path, {"epoch": 1, "model": {}})
    assert not (tmp_path / PREVIOUS).exists() and loaded(path)[0]["epoch"] == 1


def _train(tmp_path, name, config, log, **kw):
    return train_run(
        "synthetic:40", config, "hmpo", 0, tmp_path / name, "cpu", tmp_path / "cache",
        log=log, **kw,
    )  # fmt: skip


def test_training_resumes_from_the_last_good_epoch_with_the_same_weights(tmp_path):
    config = load_config("tiny", {"train.epochs": 3})
    _train(tmp_path, "straight", config, lambda *_: None)
    _train(tmp_path, "run", config, lambda *_: None, stop_after=2)
    flip = tmp_path / "run" / CHECKPOINT
    data = bytearray(flip.read_bytes())
    data[len(data) // 2] ^= 0x01
    flip.write_bytes(bytes(data))
    lines: list[str] = []
    summary = _train(tmp_path, "run", config, lines.append)
    [warning] = [line for line in lines if "warning" in line]
    assert warning.startswith("train: warning:") and "checkpoint.pt: sha256 mismatch" in warning
    assert warning.endswith(f"resuming from {PREVIOUS} (epoch 1)")
    assert any(line.endswith("resuming after epoch 1") for line in lines)
    assert summary["resumed"] and summary["epochs"] == 3
    a = load_checkpoint(tmp_path / "straight" / CHECKPOINT)
    b = load_checkpoint(tmp_path / "run" / CHECKPOINT)
    assert a["epoch"] == b["epoch"] == 3
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k


def test_training_with_no_good_checkpoint_starts_fresh_with_a_warning(tmp_path):
    config = load_config("tiny", {"train.epochs": 1})
    run = tmp_path / "run"
    run.mkdir()
    (run / CHECKPOINT).write_bytes(b"")
    (run / PREVIOUS).write_bytes(b"\x00" * 100)
    lines: list[str] = []
    summary = _train(tmp_path, "run", config, lines.append)
    [warning] = [line for line in lines if "warning" in line]
    assert (
        "checkpoint.pt: empty (0 bytes)" in warning
        and f"{PREVIOUS}: {UNREADABLE} (UnpicklingError)" in warning
    )
    assert warning.endswith("no good checkpoint, starting fresh")
    assert not summary["resumed"] and summary["epochs"] == 1
    payload, warnings = loaded(run / CHECKPOINT)
    assert payload["epoch"] == 1 and warnings == []
