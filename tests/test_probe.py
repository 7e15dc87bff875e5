"""The feature probes: a linear signal in the features is found, a shuffled one is not, and
sources without a camera give no targets."""

from __future__ import annotations

import numpy as np
import torch

from hmpo.models.config import load_config
from hmpo.models.data import make_dataset
from hmpo.models.probe import feature_probes, probe_targets


def _features(n: int = 250, f: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, f))
    w = rng.normal(size=(f, 3))
    y = x @ w + 0.3 * rng.normal(size=(n, 3))
    # (N, H, F) like the cache: the probe reads the last history slot only.
    hist = np.stack([rng.normal(size=(n, f)), x], axis=1)
    return torch.from_numpy(hist).half(), y, rng


def test_probe_finds_a_linear_signal_and_not_a_shuffled_one():
    feats, y, rng = _features()
    folds = np.arange(len(y)) % 5
    valid = np.ones_like(y, dtype=bool)
    shuffled = y[rng.permutation(len(y))]
    out = feature_probes(
        {"colour": feats}, {"signal": (y, valid), "shuffled": (shuffled, valid)}, folds
    )
    signal, control = out["colour"]["signal"], out["colour"]["shuffled"]
    assert signal["gain"] > 0.8, signal
    assert control["gain"] < 0.1, control
    assert signal["n_samples"] == len(y) and len(signal["ridge_by_fold"]) == 5


def test_probe_scores_only_valid_entries():
    feats, y, _ = _features(seed=1)
    folds = np.arange(len(y)) % 5
    valid = np.ones_like(y, dtype=bool)
    valid[::3, 0] = False
    garbage = y.copy()
    garbage[::3, 0] = 1e6  # would ruin the gain if it were scored or fitted
    out = feature_probes({"depth": feats}, {"t": (garbage, valid)}, folds)
    assert out["depth"]["t"]["gain"] > 0.8


def test_synthetic_source_has_no_probe_targets():
    config = load_config("tiny")
    ds = make_dataset("synthetic:20", "all", 0, ("skeleton",), config.data)
    assert probe_targets(ds, np.arange(len(ds))) == {}
