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


def test_active_set_rows_and_active_step_statistics(bench, capsys):
    """The active-set row and, for every row, the statistics over the active steps and the max KKT residual."""
    status = bench.main(["--steps", "6", "--backends", "fast,active-set,cvxpy", "--controllers", "c-mpc", "--json"])
    assert status == 0
    rows = {r["backend"]: r for r in json.loads(capsys.readouterr().out)}
    assert set(rows) == {"fast", "active-set", "cvxpy"}
    for r in rows.values():
        assert {"active_steps", "active_median_ms", "active_p95_ms", "max_kkt"} <= set(r)
        # from rest the first steps of C-MPC all have an active constraint
        assert r["active_steps"] == 6
        assert 0 < r["active_median_ms"] <= r["active_p95_ms"]
        assert r["max_kkt"] is not None and r["max_kkt"] > 0
    a = rows["active-set"]
    assert a["failed"] == 0 and a["agree"] == 6
    assert a["max_kkt"] <= 1e-9 and a["paths"] == {"active-set": 6}
    assert rows["fast"]["max_kkt"] > a["max_kkt"]  # Clarabel's own multipliers: accurate to its tolerance


def test_posterior_kkt_detects_a_non_optimal_point(bench, paper):
    """The NNLS-fitted KKT residual is small at an optimum and large at a point that is not one."""
    from mpccert.mpc import TrackingMPC
    from mpccert.scenario import controller_certificate
    from mpccert.simulate import initial_error_at_rest

    cert = controller_certificate(paper, "d-mpc")
    mpc = TrackingMPC(cert, backend="active-set")
    x0 = initial_error_at_rest(paper.reference())
    s = mpc.step(x0, 0)
    rho = mpc.radii(0)
    assert bench.posterior_kkt(mpc._condensed, x0, rho, s.u_pred) <= 1e-8
    assert bench.posterior_kkt(mpc._condensed, x0, rho, 0.5 * s.u_pred) > 1e-3


def test_casadi_formulation_matches_fast_path(bench, paper):
    pytest.importorskip("casadi")
    from mpccert.mpc import TrackingMPC
    from mpccert.scenario import controller_certificate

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


# --------------------------------------------------------------------------- certify_speed.py
CERTIFY_SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "certify_speed.py"


@pytest.fixture(scope="module")
def certify_bench():
    spec = importlib.util.spec_from_file_location("certify_speed_bench", CERTIFY_SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def test_certify_speed_tiny_run(certify_bench, tmp_path, capsys):
    out = tmp_path / "certify_speed.json"
    status = certify_bench.main(["--durations", "1", "--no-hover", "--output", str(out), "--json", "--quiet"])
    assert status == 0
    rows = json.loads(capsys.readouterr().out)
    saved = json.loads(out.read_text())
    assert saved["rows"] == rows and "python-flint" in saved["environment"]
    assert [r["method"] for r in rows] == ["old", "float", "rigorous"]
    for r in rows:
        assert r["case"] == "1 s" and r["intervals"] == 20 + 20
        assert r["total_cpu_s"] >= r["margin_cpu_s"] >= 0 and r["total_wall_s"] > 0
        # the new float mode reproduces the old algorithm's minima
        assert r["max_rel_vs_old"] <= 1e-12 and r["new_below_old"]
    rig = rows[2]
    assert rig["converged"] == rig["intervals"] and rig["float_inside"]
    assert rig["evaluations"] > 0 and rig["max_width"] <= 1e-9 * 20
    assert rig["rho_min_lower"] <= rows[1]["rho_min"] + 1e-11 <= rig["rho_min_upper"] + 2e-11


def test_certify_speed_table_and_targets(certify_bench):
    rows = [
        {"case": "paper", "method": "float", "total_cpu_s": 0.1, "margin_cpu_s": 0.05, "intervals": 520},
        {"case": "paper", "method": "rigorous", "total_cpu_s": 1.0, "enclosure_cpu_s": 11.0, "intervals": 520},
        {"case": "hover", "method": "float", "total_cpu_s": 0.1, "margin_cpu_s": 0.01, "intervals": 520},
    ]
    lines = certify_bench.targets(rows)
    assert any(l.startswith("  PASS  float paper") for l in lines)
    assert any(l.startswith("  MISS  rigorous paper") for l in lines)
    assert any(l.startswith("  PASS  hover") for l in lines)
    table = certify_bench.format_table(rows)
    assert "paper" in table and "-" in table.splitlines()[1]


def test_certify_speed_rejects_bad_options(certify_bench):
    for argv in (["--durations", "x"], ["--durations", "-1"], ["--repeat", "0"]):
        with pytest.raises(SystemExit):
            certify_bench.main(argv + ["--output", ""])


# --------------------------------------------------------------------------- sweep_scaling.py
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
                             "--repeat", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    _check_sweep_rows(out["rounds"], ["certificate", "closed-loop"], ["serial"])
    # one round: a serial run before and one after it
    assert [(s["kind"], s["engine"], s["rounds"]) for s in out["summary"]] == [
        ("certificate", "serial", 2), ("closed-loop", "serial", 2)]


def test_sweep_scaling_summary_is_per_round(sweep_bench):
    """Speed-ups are summarised over rounds by their median; each round's ratio is its own."""
    rows = [{"kind": "closed-loop", "engine": e, "speedup": sp, "overhead": 0.01, "cpu_overhead": 0.02,
             "points_per_s": pps} for e, sp, pps in
            [("serial", 1.0, 1.0), ("dask-2", 1.8, 1.8), ("serial", 1.0, 0.8), ("dask-2", 1.6, 1.28),
             ("serial", 1.0, 0.9), ("dask-2", 1.75, 1.575)]]
    (ser, d2) = sweep_bench.summary(rows)
    assert (ser["rounds"], ser["speedup_median"]) == (3, 1.0)
    assert (d2["speedup_median"], d2["speedup_min"], d2["speedup_max"]) == (1.75, 1.6, 1.8)
    assert d2["points_per_s_median"] == 1.575


def test_sweep_scaling_refuses_bad_repeat(sweep_bench):
    with pytest.raises(SystemExit):
        sweep_bench.main(["--repeat", "0"])


@pytest.mark.slow
def test_sweep_scaling_dask_smoke(sweep_bench, capsys):
    assert sweep_bench.main(["--cert-points", "4", "--cl-points", "0", "--workers", "1", "--duration", "1.0",
                             "--repeat", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    _check_sweep_rows(out["rounds"], ["certificate"], ["serial", "dask-1"])
    assert [r["round"] for r in out["rounds"] if r["engine"] == "serial"] == [0, 1, 2]
    for r in out["rounds"]:  # each dask-1 round over the geometric mean of the serial runs around it
        if r["engine"] == "dask-1":
            pps = {s["round"]: s["points_per_s"] for s in out["rounds"] if s["engine"] == "serial"}
            ref = (pps[r["round"] - 1] * pps[r["round"]]) ** 0.5
            assert r["speedup"] == pytest.approx(r["points_per_s"] / ref)


@pytest.mark.slow
def test_sweep_scaling_independent_ceiling(sweep_bench):
    """indep-2: two serial processes with half the points each, started together; their rows add up."""
    row = sweep_bench._independent("certificate", 4, 1.0, 2)
    assert row["engine"] == "indep-2" and row["points"] == 4 and row["errors"] == 0
    assert row["late_s"] == 0.0  # both started at the common time
    assert row["points_per_s"] == pytest.approx(4 / row["elapsed_s"])
