"""mpccert.sweeps (the API behind mpccert.sweep): sweep files, the Dask engine on a real LocalCluster, resumable results, disturbances.

One LocalCluster of 2 worker processes is started for the module.  The base
scenario is the paper's with a 1 s run and N = 5, so a point costs well under
a second once a worker has built the reference.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import sqlite3
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mpccert import hgamma_grid, paper_scenario
from mpccert.cli import main
from mpccert.errors import InvalidParameterError
from mpccert.sweeps import (
    PlantDisturbance,
    ResultStore,
    SweepError,
    load_sweep,
    parse_sweep,
    run_sweep,
    write_sweep_plots,
)
from mpccert.sweeps import sweep as sweep_api

ROOT = Path(__file__).resolve().parents[1]
VOLATILE = ("wall_s", "cpu_s", "worker", "run_id")


def _short_text() -> str:
    text = (ROOT / "mpccert" / "data" / "paper.toml").read_text(encoding="utf-8")
    text = text.replace("duration = 25.0", "duration = 1.0").replace("horizon = 20", "horizon = 5")
    assert "duration = 1.0" in text and "horizon = 5" in text
    return text


@pytest.fixture(scope="module")
def base_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("sweep_base") / "short.toml"
    p.write_text(_short_text(), encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def base(base_file):
    from mpccert import load_scenario
    from mpccert.sweeps import POOL

    scenario = load_scenario(base_file)
    POOL.prime(scenario)  # the in-process (serial) points reuse its reference and margin
    return scenario


@pytest.fixture(scope="module")
def cluster():
    """The sweep's own LocalCluster (2 workers).

    conftest.SHARED_FIXTURES puts every test using it in one xdist group, and README's test
    command runs ``--dist loadgroup``: this module's cluster tests share one xdist worker and
    one cluster (two 2-worker clusters on a 2-core machine would slow both).
    """
    pytest.importorskip("distributed")
    from distributed import Client

    from mpccert.sweep_engine import local_cluster

    cl = local_cluster(2)
    client = Client(cl)
    try:
        yield client
    finally:
        client.close()
        cl.close()


def _same(a: dict, b: dict) -> None:
    keys = {k for k in a if not (k in VOLATILE or k.endswith(".wall_s"))}
    assert keys == {k for k in b if not (k in VOLATILE or k.endswith(".wall_s"))}
    for k in keys:
        x, y = a[k], b[k]
        if isinstance(x, float) and isinstance(y, float):
            assert math.isclose(x, y, rel_tol=1e-12, abs_tol=1e-14), (k, x, y)
        else:
            assert x == y, (k, x, y)


# ------------------------------------------------------------------ sweep files
def _spec(axes, **top):
    return parse_sweep({"base": "paper", "axes": axes, **top}, source="t.toml")


def test_axis_forms():
    s = _spec({
        "outer_loop.gamma": {"grid": [0.1, 0.2]},
        "outer_loop.h": {"linspace": [0.02, 0.1, 5]},
        "vehicle.T_max": {"logspace": [40.0, 50.0, 3]},
    })
    assert s.axes[0].values == (0.1, 0.2)
    assert np.allclose(s.axes[1].values, [0.02, 0.04, 0.06, 0.08, 0.1])
    assert np.allclose(s.axes[2].values, np.geomspace(40, 50, 3))
    assert len(s) == 2 * 5 * 3 and len(s.points()) == 30
    r = _spec({"vehicle.T_max": {"random": "uniform", "low": 40.0, "high": 50.0, "count": 100, "seed": 1}})
    v = np.array(r.axes[0].values)
    assert v.size == 100 and v.min() >= 40 and v.max() <= 50 and 2.0 < v.std() < 4.0
    r2 = _spec({"vehicle.T_max": {"random": "uniform", "low": 40.0, "high": 50.0, "count": 100, "seed": 1}})
    assert r2.axes[0].values == r.axes[0].values  # seeded
    lg = _spec({"outer_loop.gamma": {"random": "log-uniform", "low": 0.01, "high": 1.0, "count": 400, "seed": 2}})
    lv = np.log10(lg.axes[0].values)
    assert abs(np.mean(lv < -1.0) - 0.5) < 0.1  # log-uniform: half the mass below the geometric midpoint
    n = _spec({"vehicle.T_max": {"random": "normal", "mean": 45.0, "std": 1.0, "count": 500, "seed": 3}})
    assert abs(np.mean(n.axes[0].values) - 45) < 0.2 and abs(np.std(n.axes[0].values) - 1) < 0.15


def test_latin_hypercube_strata():
    s = _spec(
        {"outer_loop.gamma": {"latin": "uniform", "low": 0.1, "high": 0.2},
         "vehicle.T_max": {"latin": "uniform", "low": 40.0, "high": 50.0}},
        latin={"count": 10, "seed": 4},
    )
    assert len(s) == 10  # the hypercube's dimensions are zipped, not multiplied
    g = np.array(s.axes[0].values)
    t = np.array(s.axes[1].values)
    assert sorted(np.floor((g - 0.1) / 0.01).astype(int)) == list(range(10))  # one point per stratum
    assert sorted(np.floor((t - 40.0) / 1.0).astype(int)) == list(range(10))
    # combined with a grid axis by product: 2 x 10 points
    s2 = _spec(
        {"outer_loop.h": {"grid": [0.05, 0.1]},
         "outer_loop.gamma": {"latin": "uniform", "low": 0.1, "high": 0.2},
         "vehicle.T_max": {"latin": "uniform", "low": 40.0, "high": 50.0}},
        latin={"count": 10, "seed": 4},
    )
    assert len(s2.points()) == 20


def test_zip_and_product():
    z = _spec({"outer_loop.gamma": {"grid": [0.1, 0.2]}, "vehicle.T_max": {"grid": [44.0, 46.0]}}, combine="zip")
    assert [p.params for p in z.points()] == [
        {"outer_loop.gamma": 0.1, "vehicle.T_max": 44.0}, {"outer_loop.gamma": 0.2, "vehicle.T_max": 46.0}]
    with pytest.raises(SweepError, match="one length"):
        _spec({"outer_loop.gamma": {"grid": [0.1, 0.2]}, "vehicle.T_max": {"grid": [44.0]}}, combine="zip")


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"base": "paper", "axes": {"outer_loop.gama": {"grid": [0.1]}}}, "outer_loop.gama"),
        ({"base": "paper", "axes": {"outer_loop.gamma": [0.1]}}, "must be a table"),
        ({"base": "paper", "axes": {"outer_loop.gamma": {"grid": [0.1], "linspace": [0, 1, 2]}}}, "exactly one"),
        ({"base": "paper", "axes": {"outer_loop.gamma": {"grid": ["x"]}}}, "outer_loop.gamma must be a number"),
        ({"base": "paper", "axes": {"outer_loop.horizon": {"linspace": [5, 10, 4]}}}, "takes integers"),
        ({"base": "paper", "axes": {"outer_loop.polytope": {"linspace": [1, 2, 2]}}}, "use grid"),
        ({"base": "paper", "axes": {"vehicle.T_max": {"random": "uniform", "low": 40, "high": 50, "count": 3}}}, "seed"),
        ({"base": "paper", "axes": {"vehicle.T_max": {"random": "gauss", "count": 3, "seed": 1}}}, "uniform"),
        ({"base": "paper", "axes": {"outer_loop.h": {"logspace": [-1, 1, 3]}}}, "not exponents"),
        ({"base": "paper", "axes": {"outer_loop.gamma": {"grid": [0.1, 0.1]}}}, "repeat"),
        ({"base": "nope"}, "nope"),
        ({"axes": {}}, "missing base"),
        ({"base": "paper", "colour": 1}, "colour"),
        ({"base": "paper", "combine": "cross"}, "combine"),
        ({"base": "paper", "compute": {"closed_loop": ["m-mpc"]}}, "m-mpc"),
        ({"base": "paper", "compute": {"certificate": False}}, "computes nothing"),
        ({"base": "paper", "compute": {"cascade": True}}, "closed_loop"),
        ({"base": "paper", "disturbance": {"wind_x": 1.0}}, "closed_loop"),
        ({"base": "paper", "disturbance": {"windx": 1.0}, "compute": {"closed_loop": ["c-mpc"]}}, "windx"),
        ({"base": "paper", "disturbance": {"thrust_gain": -1.0}, "compute": {"closed_loop": ["c-mpc"]}}, "thrust_gain"),
        # a disturbed cascade is allowed (issue 14); a delay of the inner loop needs the cascade
        ({"base": "paper", "disturbance": {"inner_delay": 0.01}, "compute": {"closed_loop": ["c-mpc"]}},
         "inner_delay .*only the cascade"),
        ({"base": "paper", "axes": {"disturbance.gust": {"grid": [1.0]}}}, "disturbance.gust"),
        ({"base": "paper", "axes": {'label.a"b': {"grid": [1.0]}}}, "label axis needs a name"),
    ],
)
def test_bad_sweep_files_name_the_key(data, match):
    with pytest.raises(SweepError, match=match):
        parse_sweep(data, source="bad.toml").points()


def test_cli_bad_sweep_file_exits_2(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text('base = "paper"\n[axes]\n"outer_loop.gama" = { grid = [0.1] }\n', encoding="utf-8")
    assert main(["sweep", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "outer_loop.gama" in err[0]
    f.write_text("base = \n", encoding="utf-8")
    assert main(["sweep", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2
    assert main(["sweep", str(f), "--out", str(tmp_path / "o2"), "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err


def test_base_file_is_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "design.toml").write_text(_short_text(), encoding="utf-8")
    f = tmp_path / "sub" / "s.toml"
    f.write_text('base = "design.toml"\n[axes]\n"outer_loop.gamma" = { grid = [0.1] }\n', encoding="utf-8")
    spec = load_sweep(f)
    assert spec.base["duration"] == 1.0


def test_point_ids_hash_the_resolved_parameters():
    a = _spec({"outer_loop.gamma": {"grid": [0.1, 0.2]}}).points()
    b = _spec({"outer_loop.gamma": {"grid": [0.2, 0.1]}}).points()
    assert {p.point_id for p in a} == {p.point_id for p in b}
    # gamma = 0.1 is the paper's own value: the same point as an axis that changes nothing else
    same = _spec({"outer_loop.h": {"grid": [0.05]}}).points()
    assert same[0].point_id == next(p.point_id for p in a if p.params["outer_loop.gamma"] == 0.1)
    other = _spec({"outer_loop.gamma": {"grid": [0.1]}}, compute={"closed_loop": ["c-mpc"]}).points()
    assert other[0].point_id != same[0].point_id  # what is computed is part of the key


# ------------------------------------------------------------------ disturbances (no cluster)
def test_nominal_disturbance_is_the_exact_loop(base):
    m = base.model()
    d = PlantDisturbance(substeps=7)
    d.start(m, base.reference(), 20)
    rng = np.random.default_rng(0)
    for k in range(5):
        x, u = rng.normal(size=12), rng.normal(size=3)
        assert np.allclose(d.step(k, x, u), m.A_d @ x + m.B_d @ u, rtol=1e-12, atol=1e-12)
        assert d.measure(k, x) is x
    assert d.is_nominal and not PlantDisturbance(wind=[0, 0, 1.0]).is_nominal


def test_disturbed_step_matches_the_ode(base):
    from scipy.integrate import solve_ivp

    m, ref = base.model(), base.reference()
    d = PlantDisturbance(wind=[0.7, -0.4, 0.3], drag_factor=[1.5, 0.6, 1.2], thrust_gain=1.08, substeps=200)
    k = 3
    d.start(m, ref, k + 1)
    x0 = np.random.default_rng(1).normal(size=12)
    u = np.array([0.5, -1.0, 2.0])
    D, Dt, kT, w = np.asarray(m.drag), np.asarray(m.drag) * [1.5, 0.6, 1.2], 1.08, np.array([0.7, -0.4, 0.3])

    def f(t, x):
        dx = m.A @ x + m.B @ u
        tv = ref.thrust_vector(np.array([t]))[0]
        vb = ref.velocity(np.array([t]))[0]
        dx[3:6] = -Dt * x[3:6] + kT * x[6:9] + (kT - 1) * tv + (Dt - D) * vb - w
        return dx

    h = m.h
    sol = solve_ivp(f, (k * h, (k + 1) * h), x0, rtol=1e-11, atol=1e-12)
    assert np.allclose(d.step(k, x0, u), sol.y[:, -1], rtol=1e-6, atol=1e-7)
    # and it is not the nominal step
    assert not np.allclose(d.step(k, x0, u), m.A_d @ x0 + m.B_d @ u, atol=1e-4)


def test_gusts_and_noise_are_seeded(base):
    m, ref = base.model(), base.reference()
    a, b, c = (PlantDisturbance(gust_std=1.0, gust_tau=0.5, position_noise=0.1, seed=s) for s in (1, 1, 2))
    for d in (a, b, c):
        d.start(m, ref, 400)
    wa, wb, wc = a.wind_samples(), b.wind_samples(), c.wind_samples()
    assert np.array_equal(wa, wb) and not np.allclose(wa, wc)
    assert 0.6 < wa.std() < 1.4  # the stationary Gauss-Markov process has the given std
    x = np.zeros(12)
    assert np.array_equal(a.measure(0, x), b.measure(0, x)) and not np.array_equal(a.measure(1, x), x)
    with pytest.raises(InvalidParameterError, match="gust_std"):
        PlantDisturbance(gust_std=-1.0)


def test_thrust_gain_is_applied_to_the_plant_thrust(base):
    from mpccert import TrackingMPC, simulate_outer_loop
    from mpccert.scenario import controller_certificate
    from mpccert.simulate import initial_error_at_rest

    ref, margin = base.reference(), base.margin()
    mpc = TrackingMPC(controller_certificate(base, "d-mpc"))
    x0 = initial_error_at_rest(ref)
    r = simulate_outer_loop(mpc, ref, margin, x0, disturbance=PlantDisturbance(thrust_gain=1.1))
    nominal_formula = np.linalg.norm(r.a_d_fine + ref.thrust_vector(r.t_fine), axis=1)
    assert np.allclose(r.thrust_fine, 1.1 * nominal_formula)
    assert r.extra["disturbance"]["thrust_gain"] == 1.1


def test_robustness_point_flags_a_certified_design_that_violates(base):
    # C-MPC flies close to T_max in the first second; a plant with 12 % more thrust per command exceeds it
    res = sweep_api(base, {"disturbance.thrust_gain": [1.0, 1.12]}, compute={"certificate": False,
                    "closed_loop": ["c-mpc"]}, engine="serial")
    nominal, strong = res.records
    assert nominal["error"] is None and strong["error"] is None
    assert nominal["c-mpc.certified"] and strong["c-mpc.certified"]
    assert nominal["c-mpc.constraints_kept"] and not nominal["c-mpc.violated_certified"]
    assert nominal["c-mpc.max_thrust"] <= base["vehicle.T_max"] < strong["c-mpc.max_thrust"]
    assert not strong["c-mpc.constraints_kept"] and strong["c-mpc.violated_certified"]


# ------------------------------------------------------------------ the engine on a real LocalCluster
def test_dask_grid_equals_serial(cluster, base, tmp_path):
    axes = {"outer_loop.gamma": {"grid": [0.08, 0.12, 0.3]}, "outer_loop.h": {"grid": [0.05, 0.1]}}
    par = sweep_api(base, axes, client=cluster, out=tmp_path / "par", batch_size=2)
    ser = sweep_api(base, axes, engine="serial")
    assert len(par) == len(ser) == 6 and par.computed == 6
    assert len({r["worker"] for r in par}) == 2  # both workers took part
    for a, b in zip(par.records, ser.records):
        _same(a, b)
    assert [r["holds"] for r in par] == [r["holds"] for r in ser]
    assert any(r["holds"] for r in par) and not all(r["holds"] for r in par)


def test_hgamma_agrees_with_hgamma_grid(cluster, base):
    hs, gs = [0.05, 0.1], [0.08, 0.15, 0.25]
    res = sweep_api(base, {"outer_loop.h": {"grid": hs}, "outer_loop.gamma": {"grid": gs}}, client=cluster)
    g = hgamma_grid(base.reference(), T_max=base["vehicle.T_max"], delta=base["outer_loop.delta"],
                    duration=base["duration"], horizon=base["outer_loop.horizon"], h_values=hs, gamma_values=gs)
    for r in res:
        i, j = hs.index(r["outer_loop.h"]), gs.index(r["outer_loop.gamma"])
        assert math.isclose(r["hgamma_margin"], g.margin[i, j], rel_tol=1e-12, abs_tol=1e-15)
        assert r["hgamma_holds"] == bool(g.holds[i, j])
    assert {r["hgamma_holds"] for r in res} == {True, False}


def test_a_point_that_raises_is_recorded_and_the_others_finish(cluster, base, tmp_path):
    res = sweep_api(base, {"outer_loop.gamma": {"grid": [0.1, -0.1, 0.12]}}, client=cluster, out=tmp_path, batch_size=1)
    assert len(res) == 3
    bad = [r for r in res if r["error"]]
    assert len(bad) == 1 and bad[0]["outer_loop.gamma"] == -0.1
    # the scenario rejects the value at load (issue 10), so the point records a ScenarioError naming the key
    assert bad[0]["error_class"] == "ScenarioError" and "outer_loop.gamma" in bad[0]["error"]
    assert all(r["holds"] is True for r in res if not r["error"])
    with open(tmp_path / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3 and "ScenarioError" in [r for r in rows if r["error"]][0]["error"]


def test_interrupted_sweep_resumes_without_recomputing(cluster, base, tmp_path):
    axes = {"outer_loop.gamma": {"linspace": [0.06, 0.16, 6]}}
    spec = parse_sweep({"base": "x", "axes": axes}, base=base, source="resume")
    seen = []

    def stop_half_way(done, total, elapsed):
        seen.append(done)
        if done >= 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, tmp_path, client=cluster, batch_size=1, progress=stop_half_way)
    with ResultStore(tmp_path / "results.sqlite") as st:
        first = {r["point_id"]: r["run_id"] for r in st.records()}
    assert 3 <= len(first) < 6
    again = run_sweep(spec, tmp_path, client=cluster, batch_size=1)
    assert again.skipped == len(first) and again.computed == 6 - len(first)
    db = sqlite3.connect(tmp_path / "results.sqlite")
    n, distinct = db.execute("SELECT COUNT(*), COUNT(DISTINCT point_id) FROM points").fetchone()
    assert n == distinct == 6
    runs = dict(db.execute("SELECT point_id, run_id FROM points").fetchall())
    assert all(runs[pid] == rid for pid, rid in first.items())  # nothing finished was recomputed
    assert len(set(runs.values())) == 2
    # a third run computes nothing at all
    third = run_sweep(spec, tmp_path, client=cluster)
    assert third.computed == 0 and third.skipped == 6
    assert db.execute("SELECT COUNT(*) FROM points").fetchone()[0] == 6


def test_cli_contract_columns_and_plots(cluster, base_file, tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(
        f'base = "{base_file}"\n[axes]\n"outer_loop.gamma" = {{ grid = [0.08, 0.3] }}\n'
        '"outer_loop.h" = { grid = [0.05, 0.1] }\n[compute]\ncertificate = true\nclosed_loop = ["c-mpc"]\n',
        encoding="utf-8",
    )
    out = tmp_path / "out"
    assert main(["sweep", str(f), "--out", str(out), "--scheduler", cluster.scheduler_info()["address"], "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["points"] == 4 and summary["computed"] == 4
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    need = {"point_id", "holds", "rho_star", "hgamma_holds", "hgamma_margin", "hgamma_worst_k", "error", "wall_s",
            "outer_loop.gamma", "outer_loop.h", "c-mpc.rmse_combined", "c-mpc.min_ball_margin"}
    assert need <= set(rows[0]) and len(rows) == 4
    db = sqlite3.connect(out / "results.sqlite")
    cols = {r[1] for r in db.execute("PRAGMA table_info(points)")}
    assert need <= cols
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    # re-running resumes: nothing recomputed, exit 0
    assert main(["sweep", str(f), "--out", str(out), "--scheduler", cluster.scheduler_info()["address"], "--resume",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["computed"] == 0
    assert main(["sweep-plot", str(out)]) == 0
    assert (out / "map.png").stat().st_size > 1000
    md = (out / "summary.md").read_text()
    assert "certificate holds: " in md and "Slowest points" in md
    assert main(["sweep-plot", str(out), "--metric", "no_such_column"]) == 2


def test_plots_line_and_histograms(tmp_path, base):
    a = sweep_api(base, {"outer_loop.gamma": {"grid": [0.1, 0.2, 0.3]}}, engine="serial", out=tmp_path / "line")
    files = write_sweep_plots(tmp_path / "line")
    assert [p.name for p in files] == ["line.png", "summary.md"]
    import mpccert

    assert mpccert.sweep is sweep_api and a.column("outer_loop.gamma") == [0.1, 0.2, 0.3]
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pip install pandas"):
            a.dataframe()
    else:  # pragma: no cover - pandas is optional
        assert list(a.dataframe()["outer_loop.gamma"]) == [0.1, 0.2, 0.3]
    flips = [r["holds"] for r in a]
    assert flips[0] and not flips[-1]
    assert "holds flips on outer_loop.gamma between: 0.1 and 0.2" in (tmp_path / "line" / "summary.md").read_text() \
        or "holds flips on outer_loop.gamma between: 0.2 and 0.3" in (tmp_path / "line" / "summary.md").read_text()
    sweep_api(base, {"disturbance.thrust_gain": [1.0, 1.12]}, compute={"certificate": False, "closed_loop": ["c-mpc"]},
              engine="serial", out=tmp_path / "mc")
    files = write_sweep_plots(tmp_path / "mc")
    assert files[0].name == "histograms.png"
    md = (tmp_path / "mc" / "summary.md").read_text()
    assert "c-mpc: 2 runs, constraints kept in 1 (50.0%)" in md and "certified yet violated: 1" in md


def test_a_killed_worker_loses_no_point(cluster, base, tmp_path):
    axes = {"outer_loop.gamma": {"linspace": [0.07, 0.13, 8]}}
    spec = parse_sweep({"base": "x", "axes": axes, "compute": {"closed_loop": ["c-mpc"]}}, base=base, source="kill")
    started = threading.Event()
    box: dict = {}

    def run():
        try:
            box["res"] = run_sweep(spec, tmp_path, client=cluster, batch_size=1,
                                   progress=lambda d, t, e: started.set())
        except BaseException as exc:  # pragma: no cover - reported below
            box["exc"] = exc

    th = threading.Thread(target=run)
    th.start()
    assert started.wait(120), "no point finished"
    pids = cluster.run(os.getpid)
    victim = sorted(pids.values())[0]
    os.kill(victim, signal.SIGKILL)  # a worker process of this test's own cluster
    th.join(300)
    assert not th.is_alive()
    assert "exc" not in box, box.get("exc")
    res = box["res"]
    assert len(res) == 8 and not res.errors
    db = sqlite3.connect(tmp_path / "results.sqlite")
    assert db.execute("SELECT COUNT(*), COUNT(DISTINCT point_id) FROM points").fetchone() == (8, 8)
    assert all(r["c-mpc.rmse_combined"] is not None for r in res)
    # the cluster's nanny restarts the worker; wait so later modules see two workers again
    deadline = time.time() + 60
    while len(cluster.scheduler_info()["workers"]) < 2 and time.time() < deadline:
        time.sleep(0.5)


@pytest.mark.slow
def test_example_sweep_hgamma_agrees_with_hgamma_grid(cluster, tmp_path):
    spec = load_sweep(ROOT / "examples" / "sweep_hgamma.toml")
    res = run_sweep(spec, tmp_path, client=cluster)
    hs = sorted({r["outer_loop.h"] for r in res})
    gs = sorted({r["outer_loop.gamma"] for r in res})
    b = spec.base
    g = hgamma_grid(b.reference(), T_max=b["vehicle.T_max"], delta=b["outer_loop.delta"], duration=b["duration"],
                    horizon=b["outer_loop.horizon"], h_values=hs, gamma_values=gs)
    assert not res.errors
    for r in res:
        i, j = hs.index(r["outer_loop.h"]), gs.index(r["outer_loop.gamma"])
        assert r["hgamma_holds"] == bool(g.holds[i, j])
        assert math.isclose(r["hgamma_margin"], g.margin[i, j], rel_tol=1e-12, abs_tol=1e-15)


def test_examples_are_valid_sweep_files():
    for name in ("sweep_hgamma.toml", "sweep_speed.toml", "robustness.toml"):
        spec = load_sweep(ROOT / "examples" / name)
        assert len(spec.points()) == len(spec)
    hg = load_sweep(ROOT / "examples" / "sweep_hgamma.toml")
    assert set(hg.keys) == {"outer_loop.h", "outer_loop.gamma"} and hg.base.name == "paper"
    rb = load_sweep(ROOT / "examples" / "robustness.toml")
    assert rb.disturbed and set(rb.compute.closed_loop) == {"c-mpc", "d-mpc"}
    cr = load_sweep(ROOT / "examples" / "sweep_cascade_robustness.toml")
    assert cr.disturbed and cr.compute.cascade and len(cr.points()) == 16
    assert all(0.0 <= p.disturbance["inner_delay"] <= 0.008 for p in cr.points())


@pytest.mark.slow
def test_cascade_columns(base):
    res = sweep_api(base, {"outer_loop.gamma": [0.1]}, compute={"closed_loop": ["d-mpc"], "cascade": True},
                    engine="serial")
    r = res[0]
    assert r["error"] is None
    for col in ("rmse_combined", "min_ball_margin", "min_thrust", "max_thrust", "constraints_kept"):
        assert r[f"d-mpc.cascade.{col}"] is not None
    # the cascade flies the nonlinear body: its RMSE differs from the outer loop's
    assert r["d-mpc.cascade.rmse_combined"] != r["d-mpc.rmse_combined"]


# ------------------------------------------------------------------ the sweep section of mpccert report
def test_report_sweep_section(tmp_path, base, base_file, capsys, monkeypatch):
    import mpccert.report
    from mpccert import write_report

    sdir = tmp_path / "sw"
    axes = {"outer_loop.gamma": {"grid": [0.1, 0.2, 0.3]}}
    res = sweep_api(base, axes, compute={"closed_loop": ["c-mpc"]}, engine="serial", out=sdir)
    # the certificate sections are tests/test_report.py's business (and cost seconds of figures): here the
    # report's own blocks are a stub, and the sweep section must follow them in both renderings
    stub = [mpccert.report._Heading("Stub section")]
    monkeypatch.setattr(mpccert.report, "build_blocks", lambda *a, **k: (list(stub), [], True))
    rep = write_report(base, tmp_path / "rep", simulate=False, sweep=sdir)
    md = rep.markdown.read_text(encoding="utf-8")
    html = rep.html.read_text(encoding="utf-8")
    assert md.index("## Stub section") < md.index("## Sweep: sweep()") and "Points stored: 3 of 3" in md
    assert "Sweep: sweep()" in html and "Points stored: 3 of 3" in html
    holds = sum(1 for r in res if r["holds"])
    assert 0 < holds < 3 and f"Certificate holds at {holds} of 3 points" in md
    assert f"points that raised: {len(res.errors)}." in md
    runs = sum(1 for r in res if r.get("c-mpc.constraints_kept") is not None)
    assert runs and f"| c-mpc | {runs} |" in md and "holds flips on outer_loop.gamma" in md
    assert "| hgamma |" in md  # the failing check is listed
    fig = tmp_path / "rep" / "sweep_line.png"
    assert fig in rep.figures and fig.stat().st_size > 1000 and "sweep_line.png" in html
    # a partial sweep says so: drop a row from the database
    with sqlite3.connect(sdir / "results.sqlite") as db:
        db.execute("DELETE FROM points WHERE point_id = (SELECT point_id FROM points LIMIT 1)")
    from mpccert._sweep_report import sweep_blocks

    (tmp_path / "rep2").mkdir()
    blocks, _ = sweep_blocks(sdir, tmp_path / "rep2")
    assert any("Points stored: 2 of 3 (the sweep is incomplete" in getattr(b, "text", "") for b in blocks)
    # the CLI refuses a directory without results before any work, naming the option
    assert main(["report", str(base_file), "--out", str(tmp_path / "rep3"), "--sweep", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--sweep" in err and "results.sqlite" in err and not (tmp_path / "rep3").exists()


def test_object_pool_reuses_only_what_the_point_leaves_unchanged(base):
    from mpccert.sweeps import ObjectPool

    pool = ObjectPool()
    a = pool.updated(base, {"outer_loop.gamma": 0.12})
    assert pool.hits == 0 and pool.builds == 4  # reference, model, polytope and the grid check
    b = pool.updated(base, {"outer_loop.gamma": 0.15})
    # the reference, the polytope and the grid check are shared; the model depends on gamma
    assert b.reference() is a.reference() and b.polytope() is a.polytope() and b.model() is not a.model()
    assert pool.hits == 3 and b._cache["reference_checked"]
    c = pool.updated(base, {"outer_loop.h": 0.1, "outer_loop.gamma": 0.2})
    assert c.reference() is a.reference() and pool.hits == 5  # a new h: a new model and a new grid check
    # the pooled scenario is the scenario: same values, same certificate
    direct = base.updated({"outer_loop.gamma": 0.15})
    assert b.to_dict() == direct.to_dict()
    assert b.certify().rho_star == direct.certify().rho_star and b.certify().holds == direct.certify().holds
    # a reference the validation rejects is never pooled: every point with it is rejected again
    bad = {"reference.yaw": "sqrt(t - 0.5)"}
    for _ in range(2):
        with pytest.raises(Exception, match="reference.yaw"):
            pool.updated(base, bad)


def test_parquet_export_only_with_pyarrow(tmp_path, base):
    from mpccert.sweeps import parquet_available, write_parquet

    res = sweep_api(base, {"outer_loop.gamma": [0.1, 0.2]}, engine="serial", out=tmp_path)
    if not parquet_available():
        assert not (tmp_path / "results.parquet").exists()
        with pytest.raises(ImportError, match="pip install pyarrow"):
            write_parquet(res.records, tmp_path / "x.parquet")
        pytest.skip("pyarrow is not installed: no Parquet file is written (checked), and write_parquet says why")
    import pyarrow.parquet as pq  # pragma: no cover - pyarrow is optional

    table = pq.read_table(tmp_path / "results.parquet")
    assert table.num_rows == 2 and table.column("outer_loop.gamma").to_pylist() == [0.1, 0.2]
    assert table.column("holds").to_pylist() == [r["holds"] for r in res]


# ------------------------------------------------------------------ the cascade under disturbance
def test_cascade_field_applies_the_disturbance_to_the_body(base):
    vehicle = base.vehicle()
    d = PlantDisturbance(wind=(1.0, -0.5, 0.25), thrust_gain=1.1, drag_factor=2.0, inner_delay=0.01)
    d.cascade_start(vehicle, 10, 0.05)

    def rates(y, T, Rd, W):  # a stand-in nominal field: zero rates, a torque that reads the state
        return np.zeros(18), [y[15], 0.0, 0.0]

    field = d.cascade_field(rates)
    y = np.zeros(18)
    y[3:6] = [0.3, -0.2, 0.1]
    y[6:15] = np.eye(3).ravel()
    for t, w in ((0.0, 1.0), (0.01, 2.0)):
        y[15] = w
        field(y, 20.0, None, None, t, True)  # RK4 nodes: the commanded torques are recorded
    y[15] = 3.0
    dy, tau = field(y, 20.0, None, None, 0.015)
    assert tau == [3.0, 0.0, 0.0]  # what the law commands now
    # the body gets the torque of t - 0.01 = 0.005, halfway between the nodes: 1.5
    assert np.allclose(dy[15:18], np.asarray(vehicle.J_inv) @ np.array([1.5 - 3.0, 0.0, 0.0]), rtol=1e-12)
    # v' gains -(k_T - 1) T R e3 - (D_t - D) v + w
    expect = -0.1 * 20.0 * np.array([0.0, 0.0, 1.0]) - np.asarray(vehicle.drag) * y[3:6] + [1.0, -0.5, 0.25]
    assert np.allclose(dy[3:6], expect, rtol=1e-12, atol=1e-15)
    assert np.all(dy[:3] == 0) and np.all(dy[6:15] == 0)


def test_cascade_wind_lookup_is_linear_interpolation_of_the_gust_grid(base):
    """The field's O(1) lookup of wind + gusts equals np.interp on the drawn grid, and holds the end values."""
    d = PlantDisturbance(wind=(0.5, -1.0, 0.2), gust_std=(1.0, 0.5, 0.0), gust_tau=0.3, seed=4)
    d.cascade_start(base.vehicle(), 40, 0.05)
    st = d._state
    tg, w = st["t_wind"], st["wind_grid"]
    assert np.std(w[:, 0]) > 0.1  # gusts were drawn
    rng = np.random.default_rng(2)
    for t in [*rng.uniform(-0.1, 2.1, 200), 0.0, 2.0, *tg[[1, 17, -2]]]:
        want = [np.interp(t, tg, w[:, i]) for i in range(3)]
        np.testing.assert_allclose(d._wind_at(float(t)), want, rtol=1e-13, atol=1e-13)


def test_cascade_with_a_nominal_disturbance_is_the_nominal_cascade(base):
    from mpccert.cascade import simulate_cascade

    nominal = simulate_cascade(base, controller="d-mpc", duration=0.25)
    same = simulate_cascade(base, controller="d-mpc", duration=0.25, disturbance=PlantDisturbance())
    assert np.array_equal(nominal.p, same.p) and np.array_equal(nominal.thrust, same.thrust)
    windy = simulate_cascade(base, controller="d-mpc", duration=0.25,
                             disturbance=PlantDisturbance(wind=(3.0, 0.0, 0.0), inner_delay=0.004))
    # a constant push along +x: the vehicle ends up further along +x than the nominal one
    assert windy.p[-1, 0] > nominal.p[-1, 0] + 1e-3


def test_inner_delay_needs_the_cascade():
    with pytest.raises(SweepError, match="inner_delay .*compute.cascade = true"):
        parse_sweep({"base": "paper", "disturbance": {"inner_delay": 0.01},
                     "compute": {"closed_loop": ["c-mpc"]}}, source="t.toml")
    with pytest.raises(SweepError, match="inner_delay must be a number >= 0"):
        parse_sweep({"base": "paper", "axes": {"disturbance.inner_delay": {"grid": [-0.01]}},
                     "compute": {"closed_loop": ["c-mpc"], "cascade": True}}, source="t.toml").points()
    spec = parse_sweep({"base": "paper", "axes": {"disturbance.inner_delay": {"grid": [0.0, 0.01]}},
                        "compute": {"closed_loop": ["c-mpc"], "cascade": True}}, source="t.toml")
    assert spec.disturbed and [p.disturbance["inner_delay"] for p in spec.points()] == [0.0, 0.01]


@pytest.mark.slow
def test_disturbed_cascade_points(base):
    res = sweep_api(base, {"disturbance.thrust_gain": [1.0, 1.12]},
                    compute={"certificate": False, "closed_loop": ["d-mpc"], "cascade": True},
                    disturbance={"wind": [0.5, 0.0, 0.0], "inner_delay": 0.004}, engine="serial")
    a, b = res.records
    assert a["error"] is None and b["error"] is None
    # the plant's thrust is reported (k_T times the commanded; the feedback lowers the command a little)
    assert b["d-mpc.cascade.max_thrust"] > a["d-mpc.cascade.max_thrust"]
    assert b["d-mpc.cascade.violated_certified"] == (
        b["d-mpc.certified"] and not b["d-mpc.cascade.constraints_kept"])
    assert a["d-mpc.cascade.rmse_combined"] != a["d-mpc.rmse_combined"]


def test_cascade_metrics_report_the_plants_thrust():
    from types import SimpleNamespace

    from mpccert.sweep_engine import _closed_loop_metrics

    run = SimpleNamespace(rmse=np.array([1.0, 2.0, 3.0]), rmse_combined=3.7, min_ball_margin=0.1,
                          min_polytope_margin=0.1, min_thrust=10.0, max_thrust=44.0, fallbacks=0, inaccurate=0,
                          checks=lambda: [], wall_s=1.0)
    nominal = _closed_loop_metrics(run, "c.", T_max=45.2, delta=1.0)
    assert nominal["c.max_thrust"] == 44.0 and nominal["c.constraints_kept"]
    gained = _closed_loop_metrics(run, "c.", T_max=45.2, delta=1.0, thrust_gain=1.05)
    assert gained["c.max_thrust"] == pytest.approx(46.2) and gained["c.min_thrust"] == pytest.approx(10.5)
    assert not gained["c.constraints_kept"]  # 46.2 > T_max
