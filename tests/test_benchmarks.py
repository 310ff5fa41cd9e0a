"""Smoke tests of ``benchmarks/mpc_speed.py`` (the script is loaded from its file path)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "mpc_speed.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("mpc_speed_bench", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look the module up while the class is built
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def test_main_json_smoke(bench, capsys):
    status = bench.main(["--steps", "5", "--backends", "fast,cvxpy", "--controllers", "d-mpc", "--json"])
    assert status == 0
    rows = json.loads(capsys.readouterr().out)
    assert isinstance(rows, list) and len(rows) == 2
    assert {r["backend"] for r in rows} == {"fast", "cvxpy"}
    for r in rows:
        assert {"controller", "backend", "median_ms", "p95_ms", "steps", "failed"} <= set(r)
        assert r["controller"] == "d-mpc"
        assert r["steps"] == 5
        assert isinstance(r["failed"], int) and 0 <= r["failed"] <= 5
        assert r["median_ms"] > 0 and r["p95_ms"] >= r["median_ms"]
    fast = next(r for r in rows if r["backend"] == "fast")
    # the fast row re-solves the reference run's own states: it agrees with itself exactly
    assert fast["failed"] == 0 and fast["agree"] == fast["compared"] == 5


def test_casadi_formulation_matches_fast_path(bench, paper):
    pytest.importorskip("casadi")
    from mpccert.mpc import TrackingMPC, controller_certificate

    cert = controller_certificate(paper, "c-mpc")
    ref, _ = bench.reference_run(cert, paper, 6, "c-mpc")
    fast = TrackingMPC(cert)
    cas = bench.CasadiMPC(cert)
    for k in (0, 5):
        x = ref.x[k]
        expected = fast.step(x, k)
        assert expected.optimal
        got = cas.step(x, k, guess="hold")
        assert got.success, got.status
        np.testing.assert_allclose(got.u, expected.u, rtol=0, atol=bench.AGREE_TOL)
        # the same optimal value, to solver accuracy
        assert bench.cost(cert, got.x_pred, got.u_pred) == pytest.approx(expected.cost, rel=1e-6)


def test_casadi_rows_skipped_without_casadi(bench, monkeypatch, capsys):
    monkeypatch.setattr(bench, "casadi_module", lambda: None)
    status = bench.main(["--steps", "2", "--backends", "fast,casadi-ipopt", "--controllers", "d-mpc", "--json"])
    assert status == 0
    captured = capsys.readouterr()
    rows = json.loads(captured.out)
    assert [r["backend"] for r in rows] == ["fast"]
    assert "casadi is not installed" in captured.err


SWEEP_SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "sweep_scaling.py"


@pytest.fixture(scope="module")
def sweep_bench():
    spec = importlib.util.spec_from_file_location("sweep_scaling_bench", SWEEP_SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def _check_sweep_rows(rows, kinds, engines):
    assert {(r["kind"], r["engine"]) for r in rows} == {(k, e) for k in kinds for e in engines}
    for r in rows:
        assert r["errors"] == 0 and r["points"] > 0
        assert r["points_per_s"] > 0 and r["compute_s"] > 0 and r["elapsed_s"] > 0
        # the points' own compute fits in the elapsed time the workers had
        assert r["compute_s"] <= r["elapsed_s"] * max(r["workers"], 1) * 1.05
        assert r["overhead"] == pytest.approx((r["elapsed_s"] * max(r["workers"], 1) - r["compute_s"]) / r["compute_s"])
    serial = [r for r in rows if r["engine"] == "serial"]
    assert all(r["speedup"] == pytest.approx(1.0) for r in serial)


def test_sweep_scaling_serial_smoke(sweep_bench, capsys):
    assert sweep_bench.main(["--cert-points", "2", "--cl-points", "1", "--workers", "0", "--duration", "1.0",
                             "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    _check_sweep_rows(rows, ["certificate", "closed-loop"], ["serial"])


@pytest.mark.slow
def test_sweep_scaling_dask_smoke(sweep_bench, capsys):
    assert sweep_bench.main(["--cert-points", "4", "--cl-points", "0", "--workers", "1", "--duration", "1.0",
                             "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    _check_sweep_rows(rows, ["certificate"], ["serial", "dask-1"])
