"""The documentation: its code examples run, its API reference is current, docstring examples pass."""

from __future__ import annotations

import doctest
import importlib
import re
import runpy
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
MODULES = [
    "mpccert.layout", "mpccert.model", "mpccert.reference", "mpccert.margin", "mpccert.polytope",
    "mpccert.constraints", "mpccert.stability", "mpccert.certificate", "mpccert.mpc", "mpccert.simulate",
    "mpccert.scenario", "mpccert.study", "mpccert.citations", "mpccert.claims",
]


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(encoding="utf-8"), flags=re.S)


@pytest.mark.parametrize("path", [p for p in DOCS if _python_blocks(p)], ids=lambda p: p.name)
def test_code_examples_run(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {}
    for block in _python_blocks(path):
        exec(compile(block, str(path), "exec"), namespace)  # noqa: S102 - our own documentation


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def test_api_reference_is_current_and_complete():
    build = runpy.run_path(str(ROOT / "docs" / "build_api.py"))["build"]
    text, problems = build()
    assert problems == [], problems
    assert (ROOT / "docs" / "api.md").read_text(encoding="utf-8") == text, (
        "docs/api.md is out of date: run `python docs/build_api.py`"
    )
