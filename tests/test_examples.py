"""Every example runs (the long ones are marked slow)."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _main(name: str):
    return runpy.run_path(str(EXAMPLES / name))["main"]


def test_repair_hgamma_example(capsys):
    failing, repaired = _main("repair_hgamma.py")()
    assert not failing.holds and not failing.hgamma.holds
    assert repaired.holds and repaired.hgamma.margin > 0
    assert "largest gamma" in capsys.readouterr().out


@pytest.mark.slow
def test_polytope_tradeoff_example(tmp_path):
    results = _main("polytope_tradeoff.py")(str(tmp_path))
    rmse = dict((name, comb) for name, comb, _ in results)
    assert rmse["dodecahedron"] < rmse["cube"]  # the coupled set tracks better than the decoupled one
    assert (tmp_path / "tradeoff.png").is_file()


@pytest.mark.slow
def test_paper_case_study_example(tmp_path):
    path = EXAMPLES / "paper_case_study.py"
    if not path.exists():
        pytest.skip("examples/paper_case_study.py not present")
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, str(path), str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert any(tmp_path.glob("*.png"))
