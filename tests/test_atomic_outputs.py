"""Figures and images go through hmpo.atomic with the bytes their libraries would write."""

from __future__ import annotations

import cv2
import matplotlib
import numpy as np
import pytest

from hmpo.atomic import atomic_save_figure, atomic_write_image

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def test_a_figure_is_the_file_savefig_writes_and_leaves_no_temporary(tmp_path):
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1, 2], [1, 0, 1])
    fig.savefig(tmp_path / "direct.png", dpi=50)
    assert atomic_save_figure(fig, tmp_path / "out" / "atomic.png", dpi=50).is_file()
    plt.close(fig)
    assert (tmp_path / "out" / "atomic.png").read_bytes() == (tmp_path / "direct.png").read_bytes()
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["atomic.png"]


def test_an_image_is_the_file_imwrite_writes(tmp_path):
    image = np.random.default_rng(0).integers(0, 255, (12, 16, 3), dtype=np.uint8)
    assert cv2.imwrite(str(tmp_path / "direct.png"), image)
    atomic_write_image(tmp_path / "atomic.png", image)
    assert (tmp_path / "atomic.png").read_bytes() == (tmp_path / "direct.png").read_bytes()
    with pytest.raises(cv2.error):  # an unknown format: nothing is written
        atomic_write_image(tmp_path / "atomic.nosuchformat", image)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["atomic.png", "direct.png"]
