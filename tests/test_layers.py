"""The import-layers contract (pyproject.toml, checked by ``lint-imports`` in ``make lint``)
is docs/architecture.md's layer diagram, and places every module of the loaders/ folder.

The contract is exhaustive over ``hmpo``'s children except ``loaders``, whose modules sit
in two layers (the readers and the Dataset); a new module there must join one of them.
"""

from __future__ import annotations

import re
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]


def _layers() -> list[str]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (contract,) = [c for c in config["contracts"] if c["type"] == "layers"]
    assert contract["containers"] == ["hmpo"] and contract["exhaustive"] is True
    assert contract["exhaustive_ignores"] == ["loaders"]
    return contract["layers"]


def test_architecture_diagram_is_the_contract():
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("## Layers (checked by `make lint`)", 1)[1]
    block = section.split("```text\n", 1)[1].split("```", 1)[0]
    drawn = [line.split(None, 1)[1].strip() for line in block.splitlines() if line.strip()]
    assert drawn == _layers()


def test_every_loaders_module_is_in_a_layer():
    placed = {m.strip() for layer in _layers() for m in re.split(r"[|:]", layer)}
    modules = {
        f"loaders.{p.stem}" if p.is_file() else f"loaders.{p.name}"
        for p in (ROOT / "loaders").iterdir()
        if (p.suffix == ".py" and p.stem != "__init__") or (p / "__init__.py").is_file()
    }
    assert sorted(modules - placed) == []
