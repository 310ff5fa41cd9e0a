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
#: Every module of the package: each one's docstring examples run (a module without examples passes trivially).
MODULES = sorted(
    f"mpccert.{p.stem}" for p in (Path(__file__).resolve().parents[1] / "mpccert").glob("*.py")
    if p.stem not in ("__init__", "__main__")
)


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


def test_public_namespace_is_deliberate():
    """Entry points and result types at the top; module helpers are not; every exported error is raised."""
    import inspect

    import mpccert
    from mpccert import errors

    exported = set(mpccert.__all__)
    for name in ("audit", "InitialCondition", "AttitudeGains", "certify", "Certificate", "write_report", "Report"):
        assert name in exported, name
    for helper in ("lemma2_bounds", "lemma3_bounds", "input_set_bounds", "rho_star", "to_block", "per_axis_to_block",
                   "block_to_per_axis", "sdp_mc", "lyapunov_mc", "small_gain", "dodecahedron", "cube",
                   "hgamma_condition", "initial_error_at_rest", "controller_certificate", "MpcCertWarning"):
        assert helper not in exported, helper
    assert all(hasattr(mpccert, n) for n in exported)
    assert inspect.isfunction(mpccert.audit)
    # every error class of mpccert lives in mpccert.errors and is exported at the top
    for mod_name in ("mpccert.cascade", "mpccert.sweeps", "mpccert.sweep_spec", "mpccert.sweep_engine",
                     "mpccert.sweep_store", "mpccert.scenario", "mpccert.mpc", "mpccert.reference"):
        mod = importlib.import_module(mod_name)
        for obj in vars(mod).values():
            if inspect.isclass(obj) and issubclass(obj, BaseException) and obj.__module__ == mod_name:
                assert obj.__name__ in exported, f"{mod_name}.{obj.__name__} is not exported"
    source = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "mpccert").glob("*.py") if p.name != "errors.py")
    for name in errors.__all__:
        assert name in exported, name
        cls = getattr(errors, name)
        used = re.search(rf"\b(raise\s+|except\s*\(?[\w, ]*){name}\b", source) or any(
            issubclass(getattr(errors, other), cls) and re.search(rf"raise\s+{other}\b", source)
            for other in errors.__all__ if other != name)
        assert used, f"{name} is exported but never raised"
