"""The per-dataset table of hand actions and whole-body actions (a JSON data file).

Default: ``hmpo/action_kinds.json``; ``--action-table PATH`` (or
``ActionKinds.load(path)``) swaps in another file with the same layout. A product records the
table it was made with in its ``info.json`` (``action_kinds``; :meth:`ActionKinds.from_dict`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

DEFAULT_TABLE = Path(__file__).with_name("action_kinds.json")
KINDS = ("hand", "whole_body")


@dataclass(frozen=True)
class ActionKinds:
    """Which labels of one dataset are hand actions and which whole-body actions."""

    dataset: str
    whole_body: tuple[str, ...]
    hand: tuple[str, ...]
    other: str
    unlabelled: str
    occluded_label: str = "occluded"

    def kind(self, label: str | None) -> str:
        """``"hand"`` or ``"whole_body"`` for a frame label (None = unlabelled)."""
        if label is None:
            return self.unlabelled
        if label in self.whole_body:
            return "whole_body"
        if label in self.hand:
            return "hand"
        return self.other

    def to_dict(self) -> dict:
        return {
            "whole_body": list(self.whole_body),
            "hand": list(self.hand),
            "other": self.other,
            "unlabelled": self.unlabelled,
            "occluded_label": self.occluded_label,
        }

    @classmethod
    def from_dict(cls, dataset: str, data: dict) -> ActionKinds:
        """The inverse of :meth:`to_dict`."""
        return cls(
            dataset, tuple(data["whole_body"]), tuple(data["hand"]), data["other"],
            data["unlabelled"], data["occluded_label"],
        )  # fmt: skip

    @classmethod
    def load(cls, dataset: str, path: str | os.PathLike | None = None) -> ActionKinds:
        """The entry for ``dataset`` in the table at ``path`` (default: the shipped table)."""
        path = Path(path) if path is not None else DEFAULT_TABLE
        try:
            table = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError(f"{path}: cannot read the action table ({error})") from None
        if table.get("format") != 1 or not isinstance(table.get("datasets"), dict):
            raise ValueError(f"{path}: not an action table (format 1 with 'datasets')")
        entry = table["datasets"].get(dataset)
        if entry is None:
            raise ValueError(
                f"{path}: no entry for dataset {dataset!r}; known: {sorted(table['datasets'])}"
            )
        whole, hand = tuple(entry.get("whole_body", ())), tuple(entry.get("hand", ()))
        both = sorted(set(whole) & set(hand))
        if both:
            raise ValueError(f"{path}: {dataset}: labels listed as both kinds: {both}")
        other, unlabelled = entry.get("other", "hand"), entry.get("unlabelled", "whole_body")
        for name, value in (("other", other), ("unlabelled", unlabelled)):
            if value not in KINDS:
                raise ValueError(f"{path}: {dataset}: {name} must be one of {KINDS}, not {value!r}")
        return cls(dataset, whole, hand, other, unlabelled, table.get("occluded_label", "occluded"))
