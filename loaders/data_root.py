"""Where a product's raw frames are: the dataset root a Dataset reads images from.

``hmpo augment`` records the root absolute in ``info.json`` (``root``, info version 2), so a
consumer in any working directory reads the files the product was made from. In order:

1. ``data_root=`` (an explicit folder: a moved or mounted copy);
2. the environment variable ``HMPO_DATA_ROOT`` (the same, for every consumer of a shell);
3. ``info.json``'s ``root``;
4. a product of info version 1 recorded the root only in ``report.json``, as typed to
   ``hmpo augment``: an absolute one is used; a relative one is looked for under the
   manifest folder's parents (``data/demo`` for ``data/manifests/demo``), never under the
   working directory, which says nothing about where the job ran.

A folder that is not there is an error naming where the root came from.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hmpo.manifests.metadata import ManifestInfo

DATA_ROOT_ENV = "HMPO_DATA_ROOT"


def find_data_root(
    data_root: str | os.PathLike | None, manifest_dir: str | os.PathLike, info: ManifestInfo
) -> Path:
    """The raw dataset folder of the product in ``manifest_dir`` (``info``: its info.json)."""
    manifest_dir = Path(manifest_dir)
    if data_root is not None:
        return _folder(Path(data_root), f"data_root {data_root}")
    env = os.environ.get(DATA_ROOT_ENV)
    if env:
        return _folder(Path(env), f"{DATA_ROOT_ENV}={env}")
    recorded = info.root
    if recorded:
        return _folder(
            Path(recorded), f"{manifest_dir}: the raw dataset {recorded} (info.json root)"
        )
    return _legacy_root(manifest_dir)


def _folder(path: Path, what: str) -> Path:
    if not path.is_dir():
        raise ValueError(
            f"{what} is not a directory; pass data_root= or set {DATA_ROOT_ENV} to the raw dataset"
        )
    return path.resolve()


def _legacy_root(manifest_dir: Path) -> Path:
    from hmpo.manifests.layout import REPORT_FILE

    try:
        recorded = json.loads((manifest_dir / REPORT_FILE).read_text())["root"]
    except (OSError, ValueError, KeyError, TypeError):
        recorded = None
    if isinstance(recorded, str) and recorded:
        path = Path(recorded)
        parents = manifest_dir.resolve().parents
        candidates = [path] if path.is_absolute() else [parent / path for parent in parents]
        for candidate in candidates:
            if candidate.is_dir():
                return candidate.resolve()
    raise ValueError(
        f"{manifest_dir}: cannot find the raw dataset (an older product: report.json root "
        f"{recorded!r}); pass data_root=, set {DATA_ROOT_ENV}, or rerun hmpo augment"
    )
