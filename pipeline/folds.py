"""The 5-fold split of the paper's section 6.1, by sequence.

The paper splits the original and the augmented data each into 5 subsamples and trains on
4 of each. Here a sequence's original and augmented frames share one fold, so no sequence
is ever in training and validation at once. Folds are balanced by frame count: sequences
in decreasing size (ties broken by a seeded hash of the name) each go to the fold with
the fewest frames so far (ties: the lowest fold). The result depends only on the seed,
the dataset and the sequences' names and frame counts.
"""

from __future__ import annotations

import hashlib

from manifests.schema import N_FOLDS


def assign_folds(
    frames: dict[str, int], seed: int, dataset: str, n_folds: int = N_FOLDS
) -> dict[str, int]:
    """Sequence name -> fold in 0..n_folds-1."""

    def tie(name: str) -> str:
        return hashlib.sha256(f"{int(seed)}\0{dataset}\0{name}\0folds".encode()).hexdigest()

    load = [0] * n_folds
    out: dict[str, int] = {}
    for name in sorted(frames, key=lambda n: (-int(frames[n]), tie(n))):
        fold = min(range(n_folds), key=lambda f: (load[f], f))
        out[name] = fold
        load[fold] += int(frames[name])
    return dict(sorted(out.items()))


def frames_per_fold(
    assignment: dict[str, int], frames: dict[str, int], n_folds: int = N_FOLDS
) -> list[int]:
    """Frames in each fold."""
    load = [0] * n_folds
    for name, fold in assignment.items():
        load[fold] += int(frames[name])
    return load
