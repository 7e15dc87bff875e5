"""``hmpo train``, ``hmpo pretrain`` and ``hmpo eval``: thin wrappers the ``hmpo`` command dispatches to."""

from __future__ import annotations


def train_main(argv: list[str] | None = None) -> int:
    """``hmpo train --manifests DIR --config demo --variant hmpo --fold 0 [--device cpu]``."""
    from hmpo.models.train import main

    return main(argv)


def eval_main(argv: list[str] | None = None) -> int:
    """``hmpo eval --manifests DIR [DIR...] --config demo --out runs/eval``."""
    from hmpo.models.evaluate import main

    return main(argv)


def pretrain_main(argv: list[str] | None = None) -> int:
    """``hmpo pretrain --manifests DIR --disjoint-from DIR --config demo --out FILE``."""
    from hmpo.models.pretrain import main

    return main(argv)
