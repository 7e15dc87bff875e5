"""The import-layers contract (pyproject.toml, checked by ``lint-imports`` in ``make lint``)
is docs/architecture.md's layer diagram, and places every module of the loaders/ and
hmpo/testing/ folders.

The contract is exhaustive over ``hmpo``'s children except ``loaders`` and ``testing``,
whose modules sit in two layers each (the readers and the Dataset; the fixtures and the
synthetic samples); a new module there must join one of them.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]


def _layers() -> list[str]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (contract,) = [c for c in config["contracts"] if c["type"] == "layers"]
    assert contract["containers"] == ["hmpo"] and contract["exhaustive"] is True
    assert contract["exhaustive_ignores"] == ["loaders", "testing"]
    return contract["layers"]


def test_architecture_diagram_is_the_contract():
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("## Layers (checked by `make lint`)", 1)[1]
    block = section.split("```text\n", 1)[1].split("```", 1)[0]
    drawn = [line.split(None, 1)[1].strip() for line in block.splitlines() if line.strip()]
    assert drawn == _layers()


@pytest.mark.parametrize(
    ("package", "folder"), [("loaders", "loaders"), ("testing", "hmpo/testing")]
)
def test_every_module_of_a_split_package_is_in_a_layer(package, folder):
    placed = {m.strip() for layer in _layers() for m in re.split(r"[|:]", layer)}
    modules = {
        f"{package}.{p.stem}" if p.is_file() else f"{package}.{p.name}"
        for p in (ROOT / folder).iterdir()
        if (p.suffix == ".py" and p.stem != "__init__") or (p / "__init__.py").is_file()
    }
    assert sorted(modules - placed) == []


def test_testing_package_file_imports_no_fixture():
    # hmpo.models.data imports hmpo.testing.samples, which runs this file first: an import
    # here would load fixtures (and the planner) into the models layer unseen by the linter.
    tree = ast.parse((ROOT / "hmpo" / "testing" / "__init__.py").read_text())
    assert not [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
