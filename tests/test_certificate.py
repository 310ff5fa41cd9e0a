"""The certificate: every quantity against its definition, every check able to fail."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import mpccert
from mpccert import (
    CertificateError,
    DimensionError,
    InvalidParameterError,
    OuterLoopModel,
    ThrustMargin,
    certify,
)
from mpccert.polytope import cube, dodecahedron
from mpccert.certificate import Check, lambda_value, theta_bound
from mpccert.layout import per_axis_to_block


class ConstantThrust:
    """A fake reference with a chosen thrust profile (hover-like)."""

    g = 9.81

    def __init__(self, fn):
        self.fn = fn

    def thrust(self, t):
        return self.fn(np.atleast_1d(np.asarray(t, dtype=float)))


def _by_key(checks, key):
    found = [c for c in checks if c.key == key]
    assert len(found) == 1, [c.key for c in checks]
    return found[0]


# ---------------------------------------------------------------- quantities


def test_paper_certificate_holds(paper_certificate):
    c = paper_certificate
    assert c.holds, c.to_text()
    assert len(c.checks) >= 18


def test_kappa_and_gain_definitions(paper_certificate):
    c = paper_certificate
    G = c.B_d.T @ c.M_c @ c.B_d
    assert c.kappa_sup == pytest.approx(1 / np.linalg.eigvalsh(G)[-1], rel=1e-12)
    # eq. (kappa) is strict: kappa B' M_c B < I
    assert np.linalg.eigvalsh(np.eye(3) - c.kappa * G)[0] > 0
    np.testing.assert_allclose(c.K, -c.kappa * c.B_d.T @ c.M_c @ c.A_d, rtol=0, atol=1e-14)


def test_mq_solves_eq_mq(paper_certificate):
    c = paper_certificate
    Acl = c.A_d + c.B_d @ c.K
    assert np.max(np.abs(np.linalg.eigvals(Acl))) < 1
    np.testing.assert_allclose(Acl.T @ c.M_q @ Acl - c.M_q, -np.eye(12), atol=1e-9)
    assert np.linalg.eigvalsh(c.M_q)[0] > 0


@pytest.mark.parametrize("method", ["lyapunov", "sdp"])
def test_mc_satisfies_eq_mc_both_methods(paper, method):
    c = paper.certify(mc_method=method)
    L = c.A_d.T @ c.M_c @ c.A_d - c.M_c
    eig = np.linalg.eigvalsh(0.5 * (L + L.T))
    assert eig[-1] <= 1e-8 * np.linalg.eigvalsh(c.M_c)[-1]
    assert np.linalg.eigvalsh(c.M_c)[0] == pytest.approx(1.0)
    assert c.holds, c.to_text()


def test_rho_star_lemma4_formulas(paper_certificate):
    c = paper_certificate
    a, b = c.model.alpha, c.model.beta
    r = c.rho_k
    assert c.bounds.rho_tilde_plus_min == pytest.approx(np.min(r[1:] - (a + b) * r[:-1]) / (1 - a - b), rel=1e-12)
    assert c.bounds.rho_bar_plus_min == pytest.approx(np.min(r[1:] - a * r[:-1]) / (1 - a), rel=1e-12)
    assert c.bounds.rho_min == pytest.approx(np.min(r), rel=1e-15)
    assert c.rho_star == min(c.bounds.rho_tilde_plus_min, c.bounds.rho_bar_plus_min, c.bounds.rho_min)
    assert c.u_max == pytest.approx(c.rho_star / math.sqrt(3), rel=1e-14)


def test_rho_k_covers_run_plus_horizon(paper, paper_certificate):
    m = paper.margin()
    assert paper_certificate.rho_k.size == m.steps + paper_certificate.horizon == 500 + 20


def test_lu_lambda_theta_definitions(paper_certificate):
    c = paper_certificate
    assert c.L_u * c.u_max == pytest.approx(1.01)
    sigma = np.linalg.svd(c.A_d.T @ c.M_q @ c.B_d, compute_uv=False)[0]
    lam = 2 * c.kappa * c.L_u * sigma / math.sqrt(np.linalg.eigvalsh(c.M_c)[0])
    assert c.lam == pytest.approx(lam, rel=1e-12)
    # eq. (theta) written literally
    k2 = c.kappa**2 * c.A_d.T @ c.M_c @ c.B_d @ c.R @ c.B_d.T @ c.M_c @ c.A_d
    assert c.theta >= np.linalg.eigvalsh(c.Q + k2)[-1] - 1e-12


def test_theta_bound_nondiagonal_R_covers_saturation():
    rng = np.random.default_rng(3)
    Q = np.eye(4)
    K = rng.normal(size=(2, 4))
    Rm = np.array([[1.0, 0.9], [0.9, 1.0]])
    theta = theta_bound(Q, Rm, K)
    u_max = 0.3
    for _ in range(2000):
        x = rng.normal(size=4) * rng.uniform(0.01, 10)
        s = np.clip(K @ x, -u_max, u_max)
        assert x @ Q @ x + s @ Rm @ s <= theta * (x @ x) + 1e-9
    # ... and the paper's formula alone does NOT cover a non-diagonal R:
    paper_theta = np.linalg.eigvalsh(Q + K.T @ Rm @ K)[-1]
    worst = 0.0
    for _ in range(20000):
        x = rng.normal(size=4)
        s = np.clip(K @ x, -u_max, u_max)
        worst = max(worst, (x @ Q @ x + s @ Rm @ s) - paper_theta * (x @ x))
    assert theta >= paper_theta


def test_terminal_cost_and_fallback(paper_certificate):
    c = paper_certificate
    x = np.linspace(-1, 1, 12)
    v = c.terminal_cost(x)
    assert v == pytest.approx(c.theta * (x @ c.M_q @ x + c.lam * (x @ c.M_c @ x) ** 1.5))
    u = c.saturated_gain(100 * x)
    assert np.all(np.abs(u) <= c.u_max)
    assert dodecahedron().contains(u, c.rho_star, tol=1e-12)


def test_cube_polytope_certificate(paper):
    m, margin = paper.model(), paper.margin()
    c = certify(m, margin, cube(), np.eye(12), np.eye(3), 20)
    assert c.holds
    assert c.u_max == pytest.approx(c.rho_star / math.sqrt(3))
    assert c.polytope.name == "cube"


# ---------------------------------------------------------------- checks fail


def test_hgamma_violation_is_a_failing_check_with_worst_k(paper):
    model = OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.5, h=0.05)
    c = certify(model, paper.margin(), dodecahedron(), per_axis_to_block(np.diag([100, 1, 1, 1] * 3)), [0.01, 0.01, 0.1], 20)
    assert not c.holds
    hg = _by_key(c.checks, "hgamma")
    assert not hg.holds and hg.margin < 0
    assert hg.value == pytest.approx(np.min(c.rho_k[1:] / c.rho_k[:-1]))
    assert c.hgamma.worst_k == int(np.argmin(c.rho_k[1:] / c.rho_k[:-1]))
    assert not _by_key(c.checks, "rho_star_positive").holds
    assert math.isnan(c.L_u) and math.isnan(c.lam)
    with pytest.raises(CertificateError, match="h/gamma"):
        c.verify(strict=True)


@pytest.mark.parametrize(
    "change, key",
    [
        (lambda c: {"M_c": c.M_c - 2 * np.eye(12)}, "mc_positive_definite"),
        (lambda c: {"M_c": np.eye(12)}, "mc_lyapunov"),
        (lambda c: {"kappa": 1.5 * c.kappa_sup}, "kappa_gain"),
        (lambda c: {"K": 2 * c.K}, "k_definition"),
        (lambda c: {"M_q": c.M_q + np.eye(12)}, "mq_residual"),
        (lambda c: {"L_u": 0.99 / c.u_max}, "lu_umax"),
        (lambda c: {"lam": 0.5 * c.lam}, "lambda_definition"),
        (lambda c: {"theta": 0.9 * c.theta_min}, "theta"),
        (lambda c: {"u_max": 1.1 * c.u_max}, "saturation_cube"),
        (lambda c: {"rho_k": np.r_[c.rho_k[:10], 0.5 * c.rho_k[10:]]}, "hgamma"),
        (lambda c: {"rho_k": np.r_[c.rho_k[:10], -1.0, c.rho_k[11:]]}, "reference_feasible"),
    ],
)
def test_verify_catches_each_tampered_quantity(paper_certificate, change, key):
    good = paper_certificate
    assert _by_key(good.verify(), key).holds
    bad = dataclasses.replace(good, **change(good))
    check = _by_key(bad.verify(), key)
    assert not check.holds, check
    assert check.status == "fails"
    with pytest.raises(CertificateError):
        bad.verify(strict=True)


def test_verify_recomputes_identically(paper_certificate):
    again = paper_certificate.verify(strict=True)
    assert [c.key for c in again] == [c.key for c in paper_certificate.checks]
    for a, b in zip(again, paper_certificate.checks):
        assert a.holds == b.holds
        assert a.value == pytest.approx(b.value, rel=1e-9, abs=1e-15)


def test_lu_factor_at_most_one_fails_theorem3(paper):
    c = paper.certify(lu_factor=1.0)
    assert not c.check("lu_umax").holds  # strict inequality


def test_keys_are_stable_unique_snake_case(paper_certificate):
    keys = [c.key for c in paper_certificate.checks]
    assert len(set(keys)) == len(keys)
    assert all(k.replace("_", "").isalnum() and k == k.lower() for k in keys)
    assert {"kappa_gain", "hgamma", "mc_lyapunov", "spectral_radius", "theta", "lu_umax"} <= set(keys)
    # pinned: keys are API (tests and users select by them); display names may change freely
    assert keys == [
        "spectral_radius", "unit_semisimple", "controllable", "mc_positive_definite", "mc_lyapunov", "kappa_gain",
        "k_definition", "closed_loop_schur", "mq_positive_definite", "mq_residual", "q_positive_definite",
        "r_positive_definite", "reference_feasible", "hgamma", "rho_star_positive", "rho_star_definition",
        "saturation_cube", "lu_umax", "lambda_definition", "theta",
    ]
    assert [d["key"] for d in paper_certificate.to_dict()["checks"]] == keys


def test_float_margins_are_signed_distances_with_the_tolerance_apart(paper_certificate):
    c = paper_certificate
    sr = c.check("spectral_radius")
    # A_d has the eigenvalue 1 (float: 1 + round-off): the margin is that round-off, the 1e-6 is the tolerance
    assert sr.bound == 1.0 and sr.tolerance == c.tolerances.circle
    assert sr.margin == pytest.approx(1.0 - c.marginal.spectral_radius, abs=0) and abs(sr.margin) < 1e-12
    lyap = c.check("mc_lyapunov")
    assert lyap.bound == 0.0 and lyap.tolerance == c.tolerances.lyapunov and lyap.margin == -lyap.value
    for ch in c.checks:
        m = ch.value - ch.bound if ch.relation in (">", ">=") else ch.bound - ch.value
        assert ch.margin == pytest.approx(m, abs=0)
        assert ch.status == ("holds" if ch.holds else "fails") and ch.enclosure is None


def test_check_compare_relations():
    assert Check.compare("a", "e", 1.0, "<", 1.0).holds is False
    assert Check.compare("a", "e", 1.0, "<=", 1.0).holds is True
    assert Check.compare("a", "e", 2.0, ">", 1.0).margin == 1.0
    assert Check.compare("a", "e", float("nan"), ">", 1.0).holds is False


def test_lambda_value_formula():
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    Mq, Mc = np.eye(4) * 2, np.diag([4.0, 5, 6, 7])
    sigma = np.linalg.svd(A.T @ Mq @ B, compute_uv=False)[0]
    assert lambda_value(0.3, 2.0, A, B, Mq, Mc) == pytest.approx(2 * 0.3 * 2.0 * sigma / 2.0)


# ---------------------------------------------------------------- renderings


def test_to_dict_has_required_keys_and_is_json(paper_certificate):
    d = json.loads(paper_certificate.to_json())
    for key in [
        "A_d", "B_d", "M_c", "M_q", "K", "kappa", "kappa_sup", "L_u", "lambda", "theta",
        "rho_star", "u_max", "rho_min", "rho_tilde_plus_min", "rho_bar_plus_min", "hgamma", "checks",
    ]:
        assert key in d
    assert set(d["hgamma"]) >= {"holds", "status", "worst_k", "min_ratio", "bound"}
    assert d["hgamma"]["status"] == "holds" and d["rigorous"] is False
    assert all(set(c) >= {"key", "name", "equation", "value", "bound", "holds", "margin", "tolerance", "status"}
               for c in d["checks"])
    assert all(c["status"] == "holds" and "enclosure" not in c for c in d["checks"])
    assert "rho_k_lower" not in d
    assert np.allclose(d["M_c"], paper_certificate.M_c)


def test_text_and_markdown_list_every_check(paper_certificate):
    text, md = paper_certificate.to_text(), paper_certificate.to_markdown()
    for c in paper_certificate.checks:
        assert c.display_name in text and c.display_name in md
    assert "All checks hold." in text


def test_json_of_failing_certificate_has_no_bare_nan(paper):
    model = OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.5, h=0.05)
    c = certify(model, paper.margin(), dodecahedron(), np.eye(12), np.eye(3))
    text = c.to_json()
    d = json.loads(text)
    assert "NaN" not in text and "Infinity" not in text
    assert d["L_u"] is None and d["lambda"] is None


# ---------------------------------------------------------------- bad input


def test_bad_inputs(paper):
    m, margin, poly = paper.model(), paper.margin(), dodecahedron()
    with pytest.raises(DimensionError, match="Q"):
        certify(m, margin, poly, np.eye(11), np.eye(3))
    with pytest.raises(InvalidParameterError, match="positive definite"):
        certify(m, margin, poly, -np.eye(12), np.eye(3))
    with pytest.raises(InvalidParameterError, match="symmetric"):
        certify(m, margin, poly, np.eye(12) + np.triu(np.ones((12, 12)), 1), np.eye(3))
    with pytest.raises(mpccert.NonFiniteError, match="R"):
        certify(m, margin, poly, np.eye(12), [1.0, np.nan, 1.0])
    with pytest.raises(InvalidParameterError, match="horizon"):
        certify(m, margin, poly, np.eye(12), np.eye(3), 50)
    with pytest.raises(InvalidParameterError, match="kappa_fraction"):
        certify(m, margin, poly, np.eye(12), np.eye(3), kappa_fraction=1.0)
    with pytest.raises(InvalidParameterError, match="mc_method"):
        certify(m, margin, poly, np.eye(12), np.eye(3), mc_method="magic")  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="layout"):
        certify(m, margin, poly, np.eye(12), np.eye(3), Q_layout="axis")
    other = OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.1, h=0.1)
    with pytest.raises(InvalidParameterError, match="model.h"):
        certify(other, margin, poly, np.eye(12), np.eye(3))
    with pytest.raises(InvalidParameterError, match="OuterLoopModel"):
        certify("model", margin, poly, np.eye(12), np.eye(3))  # type: ignore[arg-type]


def test_fake_reference_certificate_with_constant_thrust():
    ref = ConstantThrust(lambda t: np.full_like(t, 20.0))
    margin = ThrustMargin(ref, 30.0, 1.0, 0.05, duration=1.0, horizon=5)
    assert np.allclose(margin.rho_k, 10.0)
    m = OuterLoopModel(drag=[0.3, 0.3, 0.3], gamma=0.1, h=0.05)
    c = certify(m, margin, dodecahedron(), np.eye(12), np.eye(3))
    # constant rho: rho~+ = rho-+ = rho, so rho* = rho
    assert c.rho_star == pytest.approx(10.0)
    assert c.holds


# ---------------------------------------------------------------- closed-loop checks


def test_closed_loop_margins_are_signed_distances_with_the_allowance_apart(paper, paper_certificate):
    """SimulationResult.checks(): margin = distance to the exact bound, the solver allowance is the tolerance."""
    from mpccert import TrackingMPC, simulate_outer_loop
    from mpccert.simulate import initial_error_at_rest

    r = simulate_outer_loop(TrackingMPC(paper_certificate), paper.reference(), paper.margin(),
                            initial_error_at_rest(paper.reference()), controller="c-mpc", steps=30)
    checks = {c.key: c for c in r.checks(constraint_tol=1e-6)}
    ball = checks["ball_inter_sample"]
    assert ball.bound == 0.0 and ball.tolerance == 1e-6 and ball.margin == r.min_ball_margin
    assert ball.holds == (r.min_ball_margin >= -1e-6)
    tmin = checks["thrust_min"]
    assert tmin.bound == r.delta and tmin.margin == pytest.approx(r.min_thrust - r.delta, abs=0)
    dec = checks["cost_decrease"]
    assert dec.bound == 0.0 and dec.tolerance == 1.0 and dec.margin == -dec.value
    # demanding clearance (a negative allowance) on an active constraint fails, as a distance would say
    strict = {c.key: c for c in r.checks(constraint_tol=-1e-3)}["polytope_inter_sample"]
    assert strict.holds == (r.min_polytope_margin >= 1e-3)


def test_certificate_is_built_once_and_cannot_be_changed(paper_certificate):
    import copy
    import pickle

    c = paper_certificate
    assert isinstance(c.checks, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.checks = ()
    with pytest.raises(TypeError, match="read-only"):
        c.timings["total"] = 0.0
    with pytest.raises(TypeError, match="read-only"):
        c.timings.update(total=0.0)
    for name in ("Q", "R", "M_c", "K", "M_q", "rho_k"):
        assert not getattr(c, name).flags.writeable, name
    assert pickle.loads(pickle.dumps(c.timings)) == dict(c.timings) == copy.deepcopy(c.timings)
    json.dumps(c.to_dict()["timings"])
    with pytest.raises(InvalidParameterError, match="sequence of Check"):
        dataclasses.replace(c, checks=("not a check",))


# ------------------------------------------------------- the reader's view
from notation_helpers import assert_cites_printed_numbers, latex_label_citations  # noqa: E402

from mpccert.citations import EQUATION_NUMBERS  # noqa: E402
from mpccert.notation import UNITS, cite_text, citation_labels, describe_initial_error, unicode_math  # noqa: E402


def test_label_detector_can_fail():
    assert latex_label_citations("see eq. (h/gam cons), Theorem 2") == ["eq. (h/gam cons)", "(h/gam cons)"]
    assert latex_label_citations("eqs. (R(t)), (R(k))")
    assert latex_label_citations("eqs. (24), (28) and eq. (10d)") == []


def test_text_and_markdown_cite_the_printed_paper(paper_certificate):
    for text in (paper_certificate.to_text(), paper_certificate.to_markdown()):
        assert_cites_printed_numbers(text)
        assert f"eq. ({EQUATION_NUMBERS['h/gam cons']}), Theorem 2" in text
    for c in paper_certificate.checks:
        assert_cites_printed_numbers(c.equation + " " + c.name)


def test_json_keeps_the_labels_as_a_secondary_key(paper_certificate):
    d = {c["key"]: c for c in paper_certificate.to_dict()["checks"]}
    assert d["hgamma"]["equation"] == f"eq. ({EQUATION_NUMBERS['h/gam cons']}), Theorem 2"
    assert d["hgamma"]["equation_labels"] == ["h/gam cons"]
    assert d["reference_feasible"]["equation_labels"] == ["R(t)", "R(k)"]
    assert d["controllable"]["equation_labels"] == []
    for c in d.values():
        assert all(k.isascii() for k in c)
        assert [cite_text(f"eq. ({lab})") for lab in c["equation_labels"]] == \
            [f"eq. ({EQUATION_NUMBERS[lab]})" for lab in c["equation_labels"]]


def test_a_check_built_with_a_label_is_stored_with_the_printed_number():
    c = Check.compare("rho* > 0", "Lemma 4, eqs. (R*), (R star bound)", 1.0, ">", 0.0)
    assert c.equation == f"Lemma 4, eqs. ({EQUATION_NUMBERS['R*']}), ({EQUATION_NUMBERS['R star bound']})"
    assert c.equation_labels == ("R*", "R star bound")
    assert citation_labels("eq. (5)") == ("kappa",)
    assert cite_text("eq. (not a label)") == "eq. (not a label)"


def test_text_output_is_in_unicode_with_units(paper_certificate):
    text = paper_certificate.to_text()
    for ascii_form in ("rho~+_min", "e^{-h/gamma}", "kappa", "lambda", "Theta", "gamma =", "<=", ">="):
        assert ascii_form not in text, ascii_form
    for symbol in ("ρ̃⁺_min", "e^{−h/γ}", "ρ*", "κ", "λ", "Θ", "≤"):
        assert symbol in text, symbol
    keys = [r[0] for r in paper_certificate.quantity_rows()]
    assert set(keys) <= set(UNITS) and {c.key for c in paper_certificate.checks} <= set(UNITS)
    rho_line = next(ln for ln in text.splitlines() if ln.strip().startswith("ρ*"))
    assert "m/s²" in rho_line and f"eq. ({EQUATION_NUMBERS['R*']})" in rho_line
    assert unicode_math("||a_d(t)|| <= rho(t)") == "‖a_d(t)‖ ≤ ρ(t)"
    assert unicode_math("saturation cube inside U''") == "saturation cube inside U''"
    assert unicode_math("U'_i|k is non-empty") == "U′_i|k is non-empty"  # the set U' is not a transpose
    assert unicode_math("U'' lies in U'_{i|k}, A_d' M_c") == "U'' lies in U′_{i|k}, A_dᵀ M_c"


def test_initial_error_in_words():
    text = describe_initial_error([2, 0, -10, -0.0, 8, 4, 0, 0, 0, 0, 0, 0])
    assert "-0" not in text and "−0" not in text
    assert "p̃(0) = p̄(0) − p(0) = (2, 0, −10) m" in text and "(0, 8, 4) m/s" in text
    assert text.count("m/s²") == 2
    with pytest.raises(ValueError, match="12 entries"):
        describe_initial_error([1, 2])


# ---------------------------------------------------------- repair hints
@pytest.fixture(scope="module")
def failing_design():
    """The fast circle of examples/repair_hgamma.py with gamma = 0.2 s: the h/gamma condition fails."""
    drag = (0.26, 0.28, 0.42)
    ref = mpccert.FlatReference(["2*cos(4.4*t)", "2*sin(4.4*t)", "-10 + 2*sin(2*t)"], "0.2*t", drag=drag)
    Q = per_axis_to_block(np.diag([100, 1, 1, 1, 100, 1, 1, 1, 80, 1, 1, 1]))
    R = np.diag([0.01, 0.01, 0.1])

    def build(h, gamma):
        m = mpccert.ThrustMargin(ref, 45.21, 1.0, h, duration=10.0, horizon=20)
        return m, certify(OuterLoopModel(drag=drag, gamma=gamma, h=h), m, dodecahedron(), Q, R, 20)

    return build


def test_failing_hgamma_names_the_gamma_that_repairs_it(failing_design):
    import re

    from mpccert.repair import gamma_repair

    margin, cert = failing_design(0.05, 0.2)
    assert not cert.check("hgamma").holds
    text = cert.to_text()
    line = next(ln for ln in text.splitlines() if "repair: h/γ condition fails" in ln)
    assert f"k = {cert.hgamma.worst_k}" in line and "examples/repair_hgamma.py" in line
    g = float(re.search(r"decrease γ below ([0-9.]+) s", line).group(1))
    exact = gamma_repair(cert.hgamma.min_ratio, 0.05)
    assert g == pytest.approx(exact, rel=1e-3)
    # the value repairs it, and just above it does not (exact in gamma at fixed h)
    assert failing_design(0.05, exact * (1 - 1e-3))[1].check("hgamma").holds
    assert not failing_design(0.05, exact * (1 + 1e-3))[1].check("hgamma").holds
    assert "repair: " in text.split("ρ* > 0")[1]          # the follow-on failures carry hints too
    assert text.count("repair: ") == len(cert.failed)


def test_h_repair_names_a_sampling_period_that_repairs_it(failing_design):
    from mpccert.repair import h_repair

    margin, cert = failing_design(0.05, 0.2)
    below, above = h_repair(margin, 0.2, count=10)
    assert below is not None or above is not None
    for hh in (below, above):
        if hh is not None:
            assert failing_design(hh, 0.2)[1].check("hgamma").holds


def test_passing_certificate_has_no_repair_hints(paper_certificate):
    from mpccert.repair import repair_hints

    assert repair_hints(paper_certificate) == {}
    assert "repair:" not in paper_certificate.to_text()


def test_float_verdict_says_how_rho_was_obtained(paper):
    """The verdict line names the source of ρ(j): sampled for expressions, exact minima for polynomials."""
    import pathlib

    from mpccert.scenario import load_scenario

    cert = paper.certify()
    assert "ρ(j) sampled" in cert.to_text(margin=paper.margin())
    assert "ρ(j) sampled" in cert.to_text()  # without the margin, the weaker claim
    race = load_scenario(pathlib.Path(__file__).parents[1] / "examples" / "racetrack.toml")
    assert race.margin().exact
    text = race.certify().to_text(margin=race.margin())
    assert "ρ(j) from exact per-segment minima" in text and "ρ(j) sampled" not in text


def test_the_split_modules_keep_every_old_import_path():
    """certificate.py and rigorous.py were split (issue 15): every name stays importable from its old module."""
    import importlib

    from mpccert import certificate, rigorous

    homes = {
        "mpccert.check": ["Check", "Tolerances", "Relation", "_slug", "_num", "_jsonable", "_REL"],
        "mpccert.float_checks": ["theta_bound", "lambda_value", "_sym_eig", "_is_diagonal", "_evaluate_checks"],
        "mpccert.certificate_result": ["Certificate", "_ReadOnlyTimings", "rho_source"],
    }
    for home, names in homes.items():
        mod = importlib.import_module(home)
        for name in names:
            assert getattr(certificate, name) is getattr(mod, name), (home, name)
    for name in certificate.__all__:
        assert hasattr(certificate, name), name
    homes = {
        "mpccert.arb_linalg": ["DEFAULT_PRECISION", "_flint", "_precision", "_lo", "_hi", "_iv", "_am", "_mid",
                               "_max_rad", "_eye", "_fro", "_max_abs_lower", "_is_pd", "_sym_mid", "_lmin", "_lmax",
                               "_fmpq", "_trace_lower_radius"],
        "mpccert.rigorous_matrices": ["plant_enclosure", "_exact_generator", "_exact_left_rows", "_q_to_arb",
                                      "_structure", "_mc_hat", "projected_mc", "theta_min_upper", "saturation_level",
                                      "product_upper"],
        "mpccert.rigorous_rho": ["rho_star_enclosure", "_check_rho", "_coefficient_balls", "_r_ball", "_down", "_up",
                                 "_iv_mul_pos", "_iv_div_pos", "_term", "_constants", "_hgamma"],
    }
    for home, names in homes.items():
        mod = importlib.import_module(home)
        for name in names:
            assert getattr(rigorous, name) is getattr(mod, name), (home, name)
    for name in rigorous.__all__:
        assert hasattr(rigorous, name), name
