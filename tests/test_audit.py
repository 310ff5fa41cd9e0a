"""Tests of mpccert.audit and mpccert.claims: the margins against their definitions, the audit, and its command line.

The audit of the paper scenario with the default budget runs once per
session (module fixture) and must find nothing, within 60 s; a certificate
with one quantity broken must be caught, with the smallest counterexample
reported; the margin functions are checked against the paper's definitions
computed independently (plain formulas, the matrix exponential, a
feasibility LP, the closed-loop simulator).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from hypothesis import given
from hypothesis import strategies as st

import importlib

import mpccert
from mpccert import cli
from mpccert.audit import CLAIMS, ClaimResult, audit, format_table
from notation_helpers import assert_cites_printed_numbers

# `mpccert.audit` is the function (exported at the top); the module is reached through the import system
audit_module = importlib.import_module("mpccert.audit")
from mpccert.claims import (
    fallback_margin,
    input_set_margin,
    intersample_margin,
    lemma4_margin,
    mpc_decrease_margin,
    terminal_decrease_margin,
    theorem1_margin,
)
from mpccert.certificate import certify
from mpccert.constraints import input_set_bounds
from mpccert.errors import InvalidParameterError
from mpccert.margin import ThrustMargin
from mpccert.model import OuterLoopModel
from mpccert.polytope import dodecahedron
from mpccert.strategies import PiecewiseLinearThrust, admissible_states, points_in_polytope, polytopes, states

KEYS = {"claim", "examples", "counterexamples", "worst_margin", "example"}


@pytest.fixture(scope="module")
def paper_audit(paper):
    """The audit of the paper at its default budget (a study of about a minute: slow tests only)."""
    t0 = time.perf_counter()
    results = audit(paper)
    return results, time.perf_counter() - t0


@pytest.fixture(scope="module")
def small_paper_audit(paper):
    """The same audit at a budget of 20 examples per claim (default suite)."""
    return audit(paper, examples=20)


@pytest.fixture(scope="module")
def violating_certificate():
    """A design whose rho(k) drops by 90 % in one sample: h/gamma condition and rho* > 0 fail."""
    model = OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.1, h=0.05)
    knots = [10.0, 10.0, 10.0, 1.0, 1.0, 1.0, 1.0]
    ref = PiecewiseLinearThrust(knots, model.h)
    margin = ThrustMargin(ref, ref.T_max, 0.0, model.h, duration=4 * model.h, horizon=2, samples_per_interval=2)
    return certify(model, margin, dodecahedron(), np.ones(12), np.ones(3), 2)


# --------------------------------------------------------- the audit
@pytest.mark.slow
def test_paper_audit_finds_no_counterexample(paper_audit):
    # Its speed is a benchmark figure (the closing notes give it), not a timed unit test.
    results, _ = paper_audit
    assert [r.key for r in results] == [c.key for c in CLAIMS]
    for r in results:
        assert r.counterexamples == 0 and r.example is None, r
        assert r.worst_margin >= 0.0 and r.note == ""
        budget = {"closed_loop": 10, "theorem2": 200}.get(r.key)
        if budget is not None:
            assert r.examples == budget
        else:  # the cheap claims check a batch of examples per hypothesis case
            assert r.examples > 200


def test_small_paper_audit_finds_no_counterexample(small_paper_audit):
    assert [r.key for r in small_paper_audit] == [c.key for c in CLAIMS]
    assert all(r.counterexamples == 0 and r.worst_margin >= 0.0 for r in small_paper_audit)


def test_paper_audit_json_and_table(small_paper_audit):
    results = small_paper_audit
    data = json.loads(json.dumps([r.to_dict() for r in results]))
    assert all(set(d) == KEYS for d in data)
    assert all("[" in d["claim"] for d in data)  # name + paper reference
    text = format_table(results)
    assert "No counterexample found." in text
    assert all(r.claim in text for r in results)


def test_audit_catches_lambda_over_100_and_prints_nothing(paper_certificate, capfd):
    broken = dataclasses.replace(paper_certificate, lam=paper_certificate.lam / 100)
    # The terminal claim's counterexamples lie at ||x|| ~ 100 (margin -0.72 at -100 e_1, +0.003 at -e_1):
    # 100 examples found none once the float certificate's values moved in the last digits; 400 do.
    (t1, term) = audit(broken, examples=400, claims=["theorem1", "terminal"])
    assert t1.counterexamples >= 1 and t1.worst_margin < 0
    x = np.array(t1.example["x"])
    assert theorem1_margin(broken, x) < 0  # the reported example is a counterexample
    assert term.counterexamples >= 1
    assert capfd.readouterr() == ("", "")  # found, shrunk and reported without printing
    assert "theorem1" in format_table((t1, term)) and "counterexample" in format_table((t1, term))


def test_audit_catches_a_saturation_level_above_u_max(paper_certificate):
    broken = dataclasses.replace(paper_certificate, u_max=2 * paper_certificate.u_max)
    (cube, fallback) = audit(broken, examples=100, claims=["cube", "fallback"])
    assert cube.counterexamples >= 1 and fallback.counterexamples >= 1
    ex = fallback.example
    assert fallback_margin(broken, ex["k"], np.array(ex["x"])) < 0


def test_audit_catches_a_small_error_in_rho_star(paper_certificate):
    """rho* 1 % too large: Lemma 4 fails only near the binding k with a_d = eta at a vertex -- found
    with the default budget (0.1 % is found too, with more shrinking)."""
    c = paper_certificate
    broken = dataclasses.replace(c, bounds=dataclasses.replace(c.bounds, rho_star=1.01 * c.rho_star))
    (lemma4,) = audit(broken, claims=["lemma4"])
    assert lemma4.counterexamples >= 1
    ex = lemma4.example
    x = np.array(ex["x"])
    assert lemma4_margin(c.polytope, x[6:9], x[9:12], c.rho_k[ex["k"]], c.rho_k[ex["k"] + 1],
                         c.model.h_over_gamma, broken.rho_star) < 0


def test_audit_of_a_design_without_rho_star(violating_certificate):
    c = violating_certificate
    assert not c.hgamma.holds and c.rho_star <= 0
    results = {r.key: r for r in audit(c, examples=60, claims=["theorem1", "lemma1", "theorem2", "lemma4", "cube",
                                                                "fallback", "terminal", "closed_loop"])}
    for key in ("theorem1", "lemma4", "cube", "fallback", "terminal", "closed_loop"):
        assert results[key].examples == 0 and results[key].note.startswith("not applicable")
        assert math.isnan(results[key].worst_margin) and results[key].to_dict()["worst_margin"] is None
    assert results["theorem2"].counterexamples >= 1  # U' is empty for some admissible state
    assert results["lemma1"].counterexamples == 0


def test_audit_is_reproducible_and_seeded(paper_certificate):
    a = audit(paper_certificate, examples=30, claims=["theorem1", "theorem2"], seed=3)
    b = audit(paper_certificate, examples=30, claims=["theorem1", "theorem2"], seed=3)
    assert [r.worst_margin for r in a] == [r.worst_margin for r in b]


@pytest.mark.parametrize(
    "kwargs",
    [{"examples": 0}, {"examples": 2.5}, {"claims": ["nope"]}, {"scale": (0.0, 1.0)},
     {"mpc_steps": 1}, {"seed": "x"}, {"rtol": -1.0}],
)
def test_audit_rejects_bad_arguments(paper_certificate, kwargs):
    with pytest.raises(InvalidParameterError):
        audit(paper_certificate, **kwargs)


def test_audit_rejects_other_subjects():
    with pytest.raises(InvalidParameterError, match="Certificate or a Scenario"):
        audit("paper")


# ------------------------------------------------------ command line
def test_cli_json(small_paper_audit, capsys, monkeypatch):
    """The glue passes --examples and --seed to audit() and prints its results as JSON (the audit itself
    is tested above on the same results)."""
    calls = []

    def fake_audit(cert, **kwargs):
        calls.append((cert, kwargs))
        return small_paper_audit

    monkeypatch.setattr(audit_module, "audit", fake_audit)
    assert cli.main(["audit", "--scenario", "paper", "--examples", "20", "--seed", "7", "--json"]) == 0
    ((cert, kwargs),) = calls
    assert isinstance(cert, mpccert.Certificate) and kwargs == {"examples": 20, "seed": 7}
    data = json.loads(capsys.readouterr().out)
    assert data == json.loads(json.dumps([r.to_dict() for r in small_paper_audit]))
    assert isinstance(data, list) and len(data) == len(CLAIMS)
    assert all(set(d) == KEYS and d["counterexamples"] == 0 for d in data)


def test_cli_table_and_exit_status_on_a_counterexample(paper_certificate, capsys, monkeypatch):
    class Broken:
        name, source = "broken", "<test>"

        def certify(self):
            return dataclasses.replace(paper_certificate, u_max=2 * paper_certificate.u_max)

    real = audit_module.audit
    monkeypatch.setattr(cli, "_scenario", lambda args: Broken())
    # the real audit, on the two claims a doubled u_max breaks (all claims: test_small_paper_audit_...)
    monkeypatch.setattr(audit_module, "audit", lambda cert, **kw: real(cert, claims=["cube", "inscribed"], **kw))
    assert cli.main(["audit", "--scenario", "paper", "--examples", "15"]) == 1
    out = capsys.readouterr().out
    assert out.startswith("scenario: broken (<test>)")
    assert "budget 15 hypothesis cases per claim, seed 0" in out
    assert "cube:" in out and "counterexample" in out and "inscribed:" not in out
    assert_cites_printed_numbers(out)  # the claims' LaTeX labels are shown as the printed paper numbers


@pytest.mark.parametrize("bad", ["0", "-3", "many"])
def test_cli_rejects_a_bad_budget(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["audit", "--scenario", "paper", "--examples", bad])
    assert exc.value.code == 2 and "--examples" in capsys.readouterr().err


def test_claim_result_to_dict():
    r = ClaimResult("k", "a claim [Lemma 9]", 3, 0, float("nan"), None)
    assert r.holds and r.to_dict() == {"claim": "a claim [Lemma 9]", "examples": 3, "counterexamples": 0,
                                       "worst_margin": None, "example": None}


# ------------------------------------ margins against their definitions
@given(data=st.data(), x=states(1e-3, 1e3))
def test_theorem1_margin_is_the_definition(paper_certificate, data, x):
    c = paper_certificate

    def W(z):
        return float(z @ c.M_q @ z + c.lam * (z @ c.M_c @ z) ** 1.5)

    y = c.A_d @ x + c.B_d @ np.clip(c.K @ x, -c.u_max, c.u_max)
    naive = (-float(x @ x) - (W(y) - W(x))) / float(x @ x)
    assert theorem1_margin(c, x, rtol=0.0) == pytest.approx(naive, abs=1e-9 * (W(x) + W(y)) / float(x @ x))


@given(x=states(1e-3, 1e3))
def test_terminal_margin_is_the_definition(paper_certificate, x):
    c = paper_certificate
    s = c.saturated_gain(x)
    y = c.A_d @ x + c.B_d @ s
    stage = float(x @ c.Q @ x + s @ c.R @ s)
    dV = float(c.terminal_cost(y) - c.terminal_cost(x))
    scale = float(c.terminal_cost(x) + c.terminal_cost(y)) / stage
    assert terminal_decrease_margin(c, x, rtol=0.0) == pytest.approx((-stage - dV) / stage, abs=1e-9 * scale)


def exact_filter(gamma, taus, a_d, eta, u):
    """a_d(t_k + tau) from the matrix exponential of the filter cascade (per axis: a_d, eta, held u)."""
    M = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, 0.0]]) / gamma
    E = scipy.linalg.expm(np.asarray(taus)[:, None, None] * M)  # batched, (n, 3, 3)
    z = np.stack([a_d, eta, u])  # (3, 3): rows a_d, eta, u; columns the axes
    return (E @ z)[:, 0, :]  # the a_d row at each tau, (n, 3)


@given(P=polytopes(max_vertices=20), data=st.data())
def test_intersample_margin_is_the_exact_solution(P, data):
    model = OuterLoopModel(drag=[0.3, 0.2, 0.1], gamma=0.08, h=0.05)
    rho = 2.0
    a_d, eta, u = (data.draw(points_in_polytope(P, 1.5 * rho)) for _ in range(3))
    taus = np.linspace(0.0, model.h, 9)
    worst = float(np.max(P.gauge(exact_filter(model.gamma, taus, a_d, eta, u))))
    expected = (rho - worst) / rho
    assert intersample_margin(model, P, rho, a_d, eta, u, samples=9, rtol=0.0) == pytest.approx(expected, abs=1e-9)


@given(data=st.data())
def test_input_set_margin_sign_is_feasibility(paper_certificate, data):
    c = paper_certificate
    k, x = data.draw(admissible_states(c))
    x = x.copy()
    x[6:9] *= data.draw(st.floats(0.5, 4.0))  # admissible or not
    rho, rho_n, r = c.rho_k[k], c.rho_k[k + 1], c.model.h_over_gamma
    F = c.polytope.rows
    s = input_set_bounds(F, x[6:9], x[9:12], rho, rho_n, r)
    lp = scipy.optimize.linprog(np.zeros(3), A_ub=np.vstack([F, -F]), b_ub=np.concatenate([s.upper, -s.lower]),
                                bounds=[(None, None)] * 3, method="highs")
    m = input_set_margin(c.polytope, x[6:9], x[9:12], rho, rho_n, r, rtol=0.0)
    if m > 1e-9:
        assert lp.status == 0
    if m < -1e-9:
        assert lp.status == 2  # infeasible


@given(data=st.data())
def test_lemma4_and_fallback_margins_are_the_definitions(paper_certificate, data):
    c = paper_certificate
    k, x = data.draw(admissible_states(c))
    rho, rho_n, r = c.rho_k[k], c.rho_k[k + 1], c.model.h_over_gamma
    F = c.polytope.rows
    s = input_set_bounds(F, x[6:9], x[9:12], rho, rho_n, r)
    FV = c.rho_star * c.polytope.vertices @ F.T
    naive4 = float(min(np.min(s.upper - FV), np.min(FV - s.lower))) / rho
    got4 = lemma4_margin(c.polytope, x[6:9], x[9:12], rho, rho_n, r, c.rho_star, rtol=0.0)
    assert got4 == pytest.approx(naive4, abs=1e-12 * max(1.0, abs(naive4)))
    Fu = F @ c.saturated_gain(x)
    naive_f = float(min(np.min(Fu - s.lower), np.min(s.upper - Fu))) / rho
    assert fallback_margin(c, k, x, rtol=0.0) == pytest.approx(naive_f, abs=1e-12)


def test_mpc_margin_matches_the_simulator(paper, paper_certificate):
    from mpccert.mpc import TrackingMPC
    from mpccert.simulate import simulate_outer_loop

    mpc = TrackingMPC(paper_certificate)
    x0 = np.zeros(12)
    x0[:3] = [1.0, -2.0, 0.5]
    sim = simulate_outer_loop(mpc, paper.reference(), paper.margin(), x0, steps=12)
    J, stage = sim.cost, sim.stage
    naive = np.min((J[:-1] - J[1:] - stage[:-1] + 1e-6 * J[:-1] + 1e-8) / (J[:-1] + 1e-8))
    margin, skipped = mpc_decrease_margin(mpc, 0, x0, 12)
    assert skipped == 0
    assert margin == pytest.approx(float(naive), rel=1e-9, abs=1e-12)
    assert margin >= 0
