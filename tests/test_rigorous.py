"""The rigorous certificate: enclosures that contain the truth, statuses that can go every way.

Every check of ``certify(..., rigorous=True)`` carries an enclosure of its
margin proved in ball arithmetic (python-flint's Arb) and a status.  The tests
check the enclosures against independent float computations, the exact
structural statements behind the M_c proof, and that a broken hypothesis is
refuted (or at least not proved), never proved.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from flint import arb, arb_mat

from mpccert import (
    FlatReference,
    InvalidParameterError,
    OuterLoopModel,
    RigorousProof,
    ThrustMargin,
    certify,
)
from mpccert.constraints import rho_star
from mpccert.polytope import dodecahedron
from mpccert import rigorous as rg
from mpccert.certificate import Check, _certify

#: Round-off allowance when a float computation is compared with a rigorous
#: enclosure: the float value carries its own rounding errors (about 1e-16
#: relative per operation), the enclosure does not.
FLOAT_ALLOWANCE = 1e-12


def _rig(paper, model=None, rho_bounds=None, **kw):
    """A rigorous certificate of the paper design on given bounds of rho (default: zero-width, the float rho_k)."""
    m, o = paper.margin(), paper.values["outer_loop"]
    if rho_bounds is None:
        rho_bounds = (m.rho_k, m.rho_k)
    return _certify(model or paper.model(), m, paper.polytope(), o["Q"], o["R"], o["horizon"],
                    Q_layout=o["Q_layout"], rho_bounds=rho_bounds, **kw)


@pytest.fixture(scope="module")
def rig(paper):
    return paper.certify(rigorous=True)


@pytest.fixture(scope="module")
def rig_float_rho(paper):
    return _rig(paper)


# ---------------------------------------------------------------- the paper design is proved


def test_paper_rigorous_certificate_is_proved(rig, paper):
    assert rig.rigorous and rig.holds, rig.to_text()
    assert all(c.status == "proved" for c in rig.checks)
    assert {c.key for c in paper.certify().checks} <= {c.key for c in rig.checks}
    assert "All checks proved." in rig.to_text()
    assert isinstance(rig.proof, RigorousProof)
    # the matrix part is fast (target: the whole rigorous certificate within 10 s)
    assert rig.proof.seconds["matrices"] < 2.0


def test_mpc_radii_are_the_proved_lower_bounds(rig, paper):
    enc = paper.margin().enclosure()
    n = paper.margin().steps + rig.horizon
    np.testing.assert_array_equal(rig.rho_k, enc.lower[:n])
    np.testing.assert_array_equal(rig.rho_k_upper, enc.upper[:n])
    assert np.all(rig.rho_k <= rig.rho_k_upper)
    # rho* is the lower end of eq. (R*) on the imposed radii; the float evaluation agrees up to its round-off
    assert rig.rho_star == rig.proof.rho_star_imposed[0]
    assert rig.rho_star == pytest.approx(rho_star(rig.rho_k, rig.model.h_over_gamma).rho_star, rel=1e-13)
    lo, hi = rig.proof.rho_star_true
    assert lo <= rig.rho_star <= hi + 1e-9  # the true sequence's rho* is enclosed around it
    # the saturation level keeps the cube inside rho* P
    assert rig.u_max * np.max(np.sum(np.abs(rig.polytope.rows), axis=1)) <= rig.rho_star


def test_json_of_rigorous_certificate(rig):
    d = json.loads(rig.to_json())
    assert d["rigorous"] is True and d["holds"] is True
    n = rig.rho_k.size
    assert len(d["rho_k_lower"]) == len(d["rho_k_upper"]) == n
    assert d["hgamma"]["status"] == "proved"
    for c in d["checks"]:
        assert c["status"] == "proved"
        lo, hi = c["enclosure"]
        assert lo <= hi
        assert set(c) >= {"key", "name", "value", "bound", "relation", "margin", "tolerance", "status", "reason"}
    assert d["proof"]["M_c_distance"][1] < 1e-12


# ---------------------------------------------------------------- enclosures contain the float values


SAME_QUANTITY = [
    "mc_positive_definite", "kappa_gain", "closed_loop_schur", "mq_positive_definite", "q_positive_definite",
    "r_positive_definite", "reference_feasible", "hgamma", "rho_star_positive", "lu_umax",
]


@pytest.mark.parametrize("key", SAME_QUANTITY)
def test_every_enclosure_contains_the_float_value(paper, rig_float_rho, key):
    """On the float rho_k (zero-width bounds), each rigorous margin encloses the float margin up to its round-off."""
    flt = paper.certify().check(key)
    r = rig_float_rho.check(key)
    lo, hi = r.enclosure
    slack = FLOAT_ALLOWANCE * max(1.0, abs(flt.margin))
    assert lo - slack <= flt.margin <= hi + slack, (key, flt.margin, r.enclosure)
    assert hi - lo <= 1e-9 * max(1.0, abs(flt.margin))  # and the enclosure is tight


def test_plant_enclosure_contains_the_float_discretisation(paper):
    model = paper.model()
    A, B = rg.plant_enclosure(model)
    assert rg._max_rad(A) < 1e-30
    # scipy's expm agrees with the enclosure up to its own round-off
    for M, F in ((A, model.A_d), (B, model.B_d)):
        mid = rg._mid(M)
        assert np.max(np.abs(mid - F)) <= 1e-15 * max(1.0, np.max(np.abs(F)))


def test_proof_quantities_enclose_the_float_ones(paper, rig_float_rho):
    flt = paper.certify()
    p = rig_float_rho.proof
    assert p.lam[0] * (1 - 1e-9) <= flt.lam <= p.lam[1] * (1 + 1e-9)
    assert p.theta_min[0] - 1e-9 <= flt.theta_min <= p.theta_min[1] + 1e-9
    rs = flt.bounds.rho_star
    assert p.rho_star_imposed[0] - 1e-12 <= rs <= p.rho_star_imposed[1] + 1e-12
    radius = np.max(np.abs(np.linalg.eigvals(flt.A_d + flt.B_d @ flt.K)))
    assert p.closed_loop_radius[0] - 1e-12 <= radius <= p.closed_loop_radius[1] + 1e-12


def test_eigenvalue_brackets_contain_numpy_eigenvalues():
    rng = np.random.default_rng(11)
    for n in (2, 5, 12):
        for _ in range(6):
            X = rng.normal(size=(n, n))
            S = X @ X.T + rng.uniform(-2, 2) * np.eye(n)
            w = np.linalg.eigvalsh(S)
            with rg._precision(128):
                lo, hi = rg._lmin(rg._am(S))
                lo2, hi2 = rg._lmax(rg._am(S))
            assert lo <= w[0] + 1e-12 * max(1, abs(w[0])) and w[0] - 1e-12 * max(1, abs(w[0])) <= hi
            assert lo2 <= w[-1] + 1e-12 * abs(w[-1]) and w[-1] - 1e-12 * abs(w[-1]) <= hi2
            assert hi - lo <= 1e-9 * max(1.0, np.max(np.abs(w)))


def test_ball_cholesky_proves_and_refuses():
    with rg._precision(128):
        assert rg._is_pd(rg._am(np.diag([1.0, 2.0, 3.0])))
        assert not rg._is_pd(rg._am(np.diag([1.0, -1e-30, 3.0])))
        assert not rg._is_pd(rg._am(np.zeros((3, 3))))  # semidefinite is not definite
        # a ball that contains an indefinite matrix is not proved definite
        M = arb_mat([[arb(1), arb(0)], [arb(0), arb(0).union(arb(1))]])
        assert not rg._is_pd(M)


def test_rho_star_enclosure_contains_every_sequence_between_the_bounds():
    rng = np.random.default_rng(5)
    r = 0.5
    for _ in range(20):
        mid = 10 + np.cumsum(rng.normal(scale=0.05, size=40))
        w = rng.uniform(0, 1e-3, size=mid.size)
        lo, hi = mid - w, mid + w
        enc = rg.rho_star_enclosure(lo, hi, 0.05, 0.1)
        for _ in range(10):
            s = lo + rng.uniform(size=mid.size) * (hi - lo)
            val = rho_star(s, r).rho_star
            assert enc["true"][0] - 1e-12 <= val <= enc["true"][1] + 1e-12
        assert enc["imposed"][0] <= rho_star(lo, r).rho_star + 1e-12 <= enc["imposed"][1] + 2e-12


# ---------------------------------------------------------------- the statement about M_c


def test_mc_hat_statement_exact_on_the_unit_directions(paper, rig):
    """A_d' M_c_hat A_d - M_c_hat = P'(A_d' M_c A_d - M_c)P is exactly zero on E_p; L A_d = L; A_d E_p = E_p."""
    model = paper.model()
    with rg._precision(128):
        A, _ = rg.plant_enclosure(model)
        Mc = rg._am(rig.M_c)
        Mhat, Ep, L, P = rg._mc_hat(model, Mc)
        PE = P * Ep
        assert all(PE[i, j].is_zero() for i in range(12) for j in range(3))  # exactly, not approximately
        form = P.transpose() * (A.transpose() * Mc * A - Mc) * P
        on_unit = form * Ep
        assert all(on_unit[i, j].is_zero() for i in range(12) for j in range(3))
        direct = A.transpose() * Mhat * A - Mhat  # the same matrix computed the long way
        assert all(direct[i, j].overlaps(form[i, j]) for i in range(12) for j in range(12))
        assert (L * A - L).contains(arb_mat(3, 12)) and (A * Ep - Ep).contains(arb_mat(12, 3))
        # the projection is idempotent: projecting M_c_hat again gives it back
        again = rg._mc_hat(model, Mhat)[0]
        assert all(again[i, j].overlaps(Mhat[i, j]) for i in range(12) for j in range(12))
    assert rig.proof.stable_part[0] > 0
    lo, hi = rig.proof.M_c_distance
    assert 0 <= lo <= hi < 1e-12
    assert "M_c_hat" in rig.check("mc_lyapunov").reason


def test_structure_facts_are_exact(paper):
    ok, facts = rg._structure(paper.model())
    assert ok and "L A = 0" in facts and "A upper triangular per axis" in facts


def test_sdp_mc_is_projected_and_proved(paper):
    c = _rig(paper, mc_method="sdp")
    assert c.holds, c.to_text()
    raw = paper.certify(mc_method="sdp").M_c
    # the SDP solution is accurate to the solver's tolerance on the unit directions, the projection is exact
    assert np.linalg.norm(raw - c.M_c, 2) > 1e-8
    assert c.proof.M_c_distance[1] < 1e-12


# ---------------------------------------------------------------- refuted and undecided, for stated reasons


def test_slow_filter_refutes_the_hgamma_condition(paper):
    """gamma = 0.5 makes e^{-h/gamma}(1+h/gamma) exceed rho(k+1)/rho(k) on the paper's run: refuted, not undecided."""
    model = OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.5, h=0.05)
    c = _rig(paper, model=model)
    hg = c.check("hgamma")
    assert hg.status == "refuted" and not hg.holds
    assert hg.enclosure[1] < 0
    assert "refuted at k" in hg.reason
    assert c.proof.hgamma_refuted
    assert c.check("rho_star_positive").status == "refuted"
    assert not c.holds


def test_wide_rho_enclosure_leaves_the_hgamma_condition_undecided(paper):
    """Bounds +-5 % around rho(j): rho_lower(k+1) < c rho_upper(k) but rho_upper(k+1) > c rho_lower(k) at the worst k."""
    rho = paper.margin().rho_k
    c = _rig(paper, rho_bounds=(0.95 * rho, 1.05 * rho))
    hg = c.check("hgamma")
    assert hg.status == "undecided" and not hg.holds
    assert hg.enclosure[0] < 0 < hg.enclosure[1]
    assert "straddles 0" in hg.reason and "undecided at k" in hg.reason
    assert c.proof.hgamma_refuted == ()
    assert paper.certify().hgamma.worst_k in c.proof.hgamma_undecided
    text = c.to_text()
    assert "UNDECIDED" in text and "NOT PROVED" in text


def test_kappa_at_the_limit_is_undecided_in_double_precision_balls(paper):
    """kappa_fraction = the float just below 1 puts kappa lambda_max 4e-16 below 1.

    With 53-bit balls the enclosure of the margin is wider than that (about 1e-13): undecided.  With the
    default 128 bits it is about 3e-16 wide and the margin is proved positive.
    """
    frac = math.nextafter(1.0, 0.0)
    edge = _rig(paper, kappa_fraction=frac, prec=53).check("kappa_gain")
    assert edge.status == "undecided", edge
    assert edge.enclosure[0] < 0 < edge.enclosure[1] and "straddles 0" in edge.reason
    fine = _rig(paper, kappa_fraction=frac).check("kappa_gain")
    assert fine.status == "proved" and 0 < fine.enclosure[0] <= fine.enclosure[1] < 1e-15


def test_lu_factor_one_is_refuted_strict_inequality(paper):
    c = _rig(paper, lu_factor=1.0)
    ch = c.check("lu_umax")
    assert ch.status in ("refuted", "undecided") and not ch.holds
    if ch.status == "refuted":
        assert ch.enclosure[1] <= 0


def test_narrow_thrust_dip_between_samples_passes_the_float_certificate_but_is_refuted(paper):
    """A dip of T_bar 1e-4 s wide between two float samples: the float certificate holds, the rigorous one refutes.

    z = -10 - 2w^2 exp(-((t-t0)/w)^2) takes T_bar down by ~4 m/s^2 at t0, midway between samples of
    interval 5; rho(5) drops from 8.8 to ~4.8, so rho(5)/rho(4) falls below e^{-h/gamma}(1+h/gamma): refuted at k = 4.
    """
    h, w = 0.05, 1e-4
    t0 = 0.25 + 10.5 * h / 31
    ref = FlatReference(["0", "0", f"-10 - {2.0 * w * w!r}*exp(-((t - {t0!r})/{w!r})**2)"], drag=[0.26, 0.28, 0.42])
    margin = ThrustMargin(ref, 30.0, 1.0, h, duration=1.0, horizon=5)
    model = OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.1, h=h)
    flt = certify(model, margin, dodecahedron(), np.eye(12), np.eye(3))
    assert flt.holds  # the samples never see the dip
    rig = certify(model, margin, dodecahedron(), np.eye(12), np.eye(3), rigorous=True)
    assert not rig.holds
    assert rig.check("hgamma").status == "refuted" and rig.proof.hgamma_refuted == (4,)
    assert rig.rho_k_upper[5] < flt.rho_k[5] - 3.5
    assert rig.check("rho_star_positive").status == "refuted"
    assert "undefined because rho* <= 0" in rig.check("lu_umax").reason


# ---------------------------------------------------------------- falsification: broken hypotheses


@pytest.mark.parametrize(
    "change, key",
    [
        (lambda c: {"M_c": c.M_c - 2 * np.eye(12)}, "mc_positive_definite"),
        (lambda c: {"M_c": c.M_c - 2 * np.eye(12)}, "mc_lyapunov"),
        (lambda c: {"M_c": np.eye(12)}, "mc_hat_distance"),
        (lambda c: {"kappa": 1.5 * c.kappa_sup}, "kappa_gain"),
        (lambda c: {"K": 2 * c.K}, "k_definition"),
        (lambda c: {"M_q": c.M_q + np.eye(12)}, "mq_residual"),
        (lambda c: {"L_u": 0.99 / c.u_max}, "lu_umax"),
        (lambda c: {"lam": 0.5 * c.lam}, "lambda_definition"),
        (lambda c: {"theta": 0.9 * c.theta_min}, "theta"),
        (lambda c: {"u_max": 1.1 * c.u_max}, "saturation_cube"),
        (lambda c: {"rho_k": np.r_[c.rho_k[:10], 0.5 * c.rho_k[10:]], "rho_k_upper": np.r_[c.rho_k[:10], 0.5 * c.rho_k[10:]]}, "hgamma"),
        (lambda c: {"rho_k": np.r_[c.rho_k[:10], -1.0, c.rho_k[11:]], "rho_k_upper": np.r_[c.rho_k[:10], -0.5, c.rho_k[11:]]}, "reference_feasible"),
        (lambda c: {"bounds": dataclasses.replace(c.bounds, rho_star=1.01 * c.bounds.rho_star)}, "rho_star_definition"),
    ],
)
def test_a_broken_hypothesis_is_refuted_not_proved(rig, change, key):
    assert rig.check(key).status == "proved"
    bad = dataclasses.replace(rig, **change(rig))
    got = {c.key: c for c in bad.verify()}[key]
    assert got.status == "refuted", got
    assert not got.holds
    with pytest.raises(Exception, match="refuted"):
        bad.verify(strict=True)


def test_verify_recomputes_the_rigorous_checks(rig):
    again = rig.verify(strict=True)
    assert [c.key for c in again] == [c.key for c in rig.checks]
    assert all(c.status == "proved" for c in again)


# ---------------------------------------------------------------- semantics and input


def test_status_rules_for_strict_and_non_strict_relations():
    assert rg._status(0.0, 0.0, "<=", 0.0) == "proved"
    assert rg._status(0.0, 0.0, "<", 0.0) == "refuted"
    assert rg._status(-1e-12, 1e-12, ">", 0.0) == "undecided"
    assert rg._status(-2.0, -1.0, ">=", 0.0) == "refuted"
    assert rg._status(-2e-9, -1e-9, "<=", 5e-9) == "proved"  # within the stated tolerance
    assert rg._status(-math.inf, math.inf, ">", 0.0) == "undecided"


def test_float_checks_margin_is_the_signed_distance_and_tolerance_is_separate():
    c = Check.compare("x", "e", 1.0 + 1e-12, "<=", 1.0, key="x", tolerance=1e-9)
    assert c.margin == pytest.approx(-1e-12) and c.holds and c.tolerance == 1e-9 and c.status == "holds"
    c = Check.compare("x", "e", 1.0 + 1e-6, "<=", 1.0, key="x", tolerance=1e-9)
    assert not c.holds and c.status == "fails"
    # a negative tolerance demands clearance
    assert not Check.compare("p", "e", 1e-12, ">", 0.0, tolerance=-1e-10).holds
    assert Check.compare("p", "e", 1e-9, ">", 0.0, tolerance=-1e-10).holds
    assert Check.compare("Some name (x)", "e", 1, "<", 2).key == "some_name_x"


def test_float_text_shows_the_tolerance_separately(paper_certificate):
    text = paper_certificate.to_text()
    assert "spectral radius of A_d ≤ 1" in text
    line = [ln for ln in text.splitlines() if "spectral radius of A_d ≤ 1" in ln][0]
    assert "(tolerance 1e-06)" in line
    assert paper_certificate.check("spectral_radius").margin == pytest.approx(
        1.0 - paper_certificate.marginal.spectral_radius
    )


def test_bad_rho_bounds_are_rejected(paper):
    rho = paper.margin().rho_k
    with pytest.raises(InvalidParameterError, match="j = 3"):
        _rig(paper, rho_bounds=(np.r_[rho[:3], rho[3] + 1, rho[4:]], rho))
    with pytest.raises(InvalidParameterError, match="needs"):
        _rig(paper, rho_bounds=(rho[:100], rho[:100]))
    with pytest.raises(InvalidParameterError, match="finite"):
        _rig(paper, rho_bounds=(np.r_[np.nan, rho[1:]], rho))
    with pytest.raises(InvalidParameterError, match="rigorous"):
        m, o = paper.margin(), paper.values["outer_loop"]
        certify(paper.model(), m, paper.polytope(), o["Q"], o["R"], rigorous="yes")  # type: ignore[arg-type]


def test_check_lookup_by_key(rig):
    assert rig.check("kappa_gain").equation == "eq. (5)"          # the printed number (paper note 44)
    assert rig.check("kappa_gain").equation_labels == ("kappa",)
    with pytest.raises(InvalidParameterError, match="kappa_gian"):
        rig.check("kappa_gian")
