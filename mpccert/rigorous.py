r"""Rigorous proofs of the certificate's checks, in ball arithmetic (python-flint's Arb).

:func:`~mpccert.certificate.certify` with ``rigorous=True`` replaces every
float comparison of the certificate by a proof: each check gets a rigorous
enclosure ``[lo, hi]`` of its margin (the signed distance to its bound) and a
status ``"proved"`` (the whole enclosure satisfies the relation),
``"refuted"`` (none of it does) or ``"undecided"`` (the enclosure straddles
the bound).  Arb's balls are rounded outward, so an enclosure contains the
exact value of the quantity for the exact reals the inputs stand for (the
floats ``h``, ``gamma``, ``drag``, the stored matrices ``M_c``, ``M_q``,
``K``, ``Q``, ``R``, the scalars ``kappa``, ``L_u``, ``lam``, ``theta``, and
the proved bounds of :math:`\rho(j)`).

What is proved, and about which matrices (docs/theory.md, section
"Rigorous certificate", and docs/paper-notes.md, notes 33-37):

* :math:`A_d = e^{A h}`, :math:`B_d = \int_0^h e^{As}\,ds\,B` are enclosed by
  ``arb_mat.exp`` of the augmented matrix built in ball arithmetic from
  ``h``, ``gamma`` and ``drag`` (the float ``model.A_d`` differs from them by
  round-off).
* Marginal stability from the structure, in exact rational arithmetic
  (``fmpq``): :math:`A` is upper triangular per axis in the order
  ``[p v a_d eta]``, so the eigenvalues of :math:`A_d` are exactly
  :math:`e^{h\,\mathrm{diag}(A)} = (1, e^{-d_ih}, e^{-h/\gamma}, e^{-h/\gamma})`;
  :math:`A E_p = 0` and :math:`LA = 0` with the position unit vectors
  :math:`E_p` (12x3) and the left null rows :math:`L` (3x12, per axis
  :math:`w = [1, 1/d, \gamma/d, \gamma/d]`), hence :math:`A_dE_p = E_p`,
  :math:`LA_d = L`, :math:`LE_p = I`: the eigenvalue 1 is semisimple.
* Eq. (Mc) is proved for :math:`\hat M_c = L^\top M_1 L + P^\top M_c P`
  (:math:`M_1 = E_p^\top M_cE_p`, :math:`P = I - E_pL`), not for the float
  :math:`M_c`: since :math:`PA_d = A_dP` and :math:`LA_d = L`,
  :math:`A_d^\top\hat M_cA_d - \hat M_c = P^\top(A_d^\top M_cA_d - M_c)P`,
  exactly zero on :math:`E_p` and negative definite on
  :math:`\mathrm{im}\,P = \ker L` when
  :math:`V^\top(M_c - A_d^\top M_cA_d)V \succ 0` for the exact basis
  :math:`V = P[:, 3{:}12]` (proved by a ball Cholesky factorisation).  The
  distance :math:`\|M_c - \hat M_c\|_2` is enclosed and reported (the MPC
  uses the float :math:`M_c`).
* Eqs. (kappa), (smallgain), (Mq), (lambda eq), (theta) are evaluated with
  :math:`\hat M_c` and the exact :math:`\hat K = -\kappa B_d^\top\hat M_cA_d`;
  :math:`A_d + B_d\hat K` is Schur by the Lyapunov certificate
  :math:`M_q - (A_d+B_d\hat K)^\top M_q(A_d+B_d\hat K) \succ 0` (float
  :math:`M_q`, verified in balls); the exact solution :math:`\hat M_q` of eq.
  (Mq) lies within :math:`\|E\|\,\|M_q\|/(1-\|E\|)` of :math:`M_q`, with
  :math:`E` the enclosed residual, and :math:`\lambda` is enclosed with it.
* Eigenvalue bounds: :math:`\lambda_{\min}(S) \ge \mu` is proved by a ball
  Cholesky factorisation of :math:`S - \mu I` (every symmetric matrix in the
  balls is then positive definite); :math:`\lambda_{\min}(S) \le` the Rayleigh
  quotient of a float eigenvector, evaluated in balls.
* The thrust margin: the MPC imposes the proved lower bounds
  :math:`\underline\rho(j)`; Lemma 4 is evaluated on them and the
  certificate's :math:`\rho^*` is the lower end of that enclosure.  The h/γ
  condition at ``k`` is proved when :math:`\underline\rho(k+1) >
  c\,\bar\rho(k)` and refuted when :math:`\bar\rho(k+1) < c\,\underline\rho(k)`,
  :math:`c = e^{-h/\gamma}(1+h/\gamma)` enclosed.

Where it lives: this module holds the proof record :class:`RigorousProof`
and :func:`rigorous_checks` (every check proved, in the order and with the
keys of the float certificate); the ball-arithmetic primitives are in
:mod:`mpccert.arb_linalg`, the exact plant, :math:`\hat M_c` and the proved
set-up values in :mod:`mpccert.rigorous_matrices`, the thrust-margin part
(Lemma 4, the h/γ condition) in :mod:`mpccert.rigorous_rho`.  Every name is
re-exported here.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import numpy.typing as npt

from .arb_linalg import (  # noqa: F401 - re-exported: these names lived here
    DEFAULT_PRECISION,
    _am,
    _eye,
    _flint,
    _fmpq,
    _fro,
    _hi,
    _is_pd,
    _iv,
    _lmax,
    _lmin,
    _lo,
    _max_abs_lower,
    _max_rad,
    _mid,
    _precision,
    _sym_mid,
    _trace_lower_radius,
)
from .ball import is_ball
from .check import Check
from .rigorous_matrices import (  # noqa: F401 - re-exported: these names lived here
    _exact_generator,
    _exact_left_rows,
    _mc_hat,
    _q_to_arb,
    _structure,
    plant_enclosure,
    product_upper,
    projected_mc,
    saturation_level,
    theta_min_upper,
)
from .rigorous_rho import (  # noqa: F401 - re-exported: these names lived here
    _check_rho,
    _coefficient_balls,
    _constants,
    _down,
    _hgamma,
    _iv_div_pos,
    _iv_mul_pos,
    _r_ball,
    _term,
    _up,
    rho_star_enclosure,
)

__all__ = ["RigorousProof", "DEFAULT_PRECISION", "plant_enclosure", "rho_star_enclosure", "rigorous_checks"]

FloatArray = npt.NDArray[np.float64]


# ------------------------------------------------------------------ the proof record


@dataclass(frozen=True, eq=False)
class RigorousProof:
    r"""What the rigorous certificate proved, with the enclosures behind its checks.

    Every pair is a rigorous enclosure ``(lo, hi)``.

    Attributes
    ----------
    precision : int
        Working precision [bits].
    structure : str
        The exact structural facts used (empty if one of them failed).
    A_d_radius : float
        Largest radius of the enclosure of :math:`A_d`.
    A_d_float_deviation : float
        Largest :math:`|A_{d,\text{float}} - \mathrm{mid}|` (round-off of
        ``scipy.linalg.expm``).
    M_c_hat : (12, 12) ndarray
        Midpoints of the enclosure of the proved matrix :math:`\hat M_c`.
    M_c_distance : (float, float)
        :math:`\|M_c - \hat M_c\|_2`.
    stable_part : (float, float)
        :math:`\lambda_{\min}(V^\top(M_c - A_d^\top M_cA_d)V)` (> 0: the
        strict decrease of :math:`\hat M_c` off the unit directions).
    stable_radius : (float, float)
        Spectral radius of :math:`A_d` on :math:`\ker L` (exact:
        :math:`\max(e^{-d_ih}, e^{-h/\gamma})`).
    kappa_lambda : (float, float)
        :math:`\kappa\lambda_{\max}(B_d^\top\hat M_cB_d)`.
    closed_loop_radius : (float, float)
        Spectral radius of :math:`A_d + B_d\hat K`.
    M_q_hat_distance : float
        Upper bound of :math:`\|\hat M_q - M_q\|_2`, :math:`\hat M_q` the
        exact solution of eq. (Mq).
    lam : (float, float)
        :math:`\lambda` of eq. (lambda eq) for the exact matrices.
    theta_min : (float, float)
        The lower bound of :math:`\Theta` in eq. (theta).
    rho_star_imposed : (float, float)
        Eq. (R*) on the imposed radii :math:`\underline\rho(j)`.
    rho_star_true : (float, float)
        Eq. (R*) on the true :math:`\rho(j)`, by interval arithmetic on
        :math:`[\underline\rho(j), \bar\rho(j)]`.
    hgamma_margin : (float, float)
        :math:`\min_k \rho(k+1)/\rho(k) - e^{-h/\gamma}(1+h/\gamma)`.
    hgamma_bound : (float, float)
        :math:`e^{-h/\gamma}(1+h/\gamma)`.
    hgamma_undecided, hgamma_refuted : tuple of int
        The ``k`` at which the h/γ condition is undecided / refuted.
    seconds : dict
        Wall time [s] of the matrix part and of the thrust-margin part.
    """

    precision: int
    structure: str
    A_d_radius: float
    A_d_float_deviation: float
    M_c_hat: FloatArray
    M_c_distance: tuple[float, float]
    stable_part: tuple[float, float]
    stable_radius: tuple[float, float]
    kappa_lambda: tuple[float, float]
    closed_loop_radius: tuple[float, float]
    M_q_hat_distance: float
    lam: tuple[float, float]
    theta_min: tuple[float, float]
    rho_star_imposed: tuple[float, float]
    rho_star_true: tuple[float, float]
    hgamma_margin: tuple[float, float]
    hgamma_bound: tuple[float, float]
    hgamma_undecided: tuple[int, ...]
    hgamma_refuted: tuple[int, ...]
    seconds: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: every enclosure as ``[lo, hi]`` (``M_c_hat`` left out; it is in ``M_c`` up to ``M_c_distance``)."""
        out: dict[str, Any] = {}
        for k, v in self.__dict__.items():
            if k == "M_c_hat":
                continue
            out[k] = list(v) if isinstance(v, tuple) else v
        return out



# ------------------------------------------------------------------ checks


def _status(m_lo: float, m_hi: float, relation: str, tolerance: float) -> str:
    strict = relation in ("<", ">")
    t = tolerance
    if strict:
        if m_lo > -t:
            return "proved"
        if m_hi <= -t:
            return "refuted"
    else:
        if m_lo >= -t:
            return "proved"
        if m_hi < -t:
            return "refuted"
    return "undecided"


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def _check(
    key: str,
    name: str,
    equation: str,
    value: tuple[float, float],
    relation: str,
    bound: float,
    *,
    tolerance: float = 0.0,
    margin: tuple[float, float] | None = None,
    note: str = "",
) -> Any:
    """A rigorous Check from the enclosure of its value (or of its margin)."""
    arb = _flint().arb
    v_lo, v_hi = value
    if margin is None:
        if not (math.isfinite(v_lo) and math.isfinite(v_hi)):
            margin = (-math.inf, math.inf)
        elif relation in (">", ">="):
            margin = (_lo(arb(v_lo) - arb(bound)), _hi(arb(v_hi) - arb(bound)))
        else:
            margin = (_lo(arb(bound) - arb(v_hi)), _hi(arb(bound) - arb(v_lo)))
    m_lo, m_hi = margin
    status = _status(m_lo, m_hi, relation, tolerance)
    enc = f"enclosure [{_fmt(m_lo)}, {_fmt(m_hi)}] of the margin"
    limit = "0" if tolerance == 0 else f"-tolerance = {_fmt(-tolerance)}"
    if status == "proved":
        reason = f"{enc} is above {limit}" if m_lo > -tolerance else f"{enc} is at least {limit}"
    elif status == "refuted":
        reason = f"{enc} is below {limit}" if m_hi < -tolerance else f"{enc} is at most {limit} (strict relation)"
    elif not math.isfinite(m_lo) and not math.isfinite(m_hi):
        reason = "no finite enclosure could be computed"
    else:
        reason = f"{enc} straddles {limit}"
    if note:
        reason = f"{reason}; {note}"
    mid = lambda a, b: 0.5 * (a + b) if math.isfinite(a) and math.isfinite(b) else math.nan  # noqa: E731
    return Check(
        name, equation, mid(v_lo, v_hi), float(bound), relation, status == "proved", mid(m_lo, m_hi),  # type: ignore[arg-type]
        key=key, tolerance=float(tolerance), status=status, enclosure=(m_lo, m_hi), reason=reason,
    )



def rigorous_checks(c: Any, *, prec: int = DEFAULT_PRECISION) -> tuple[tuple[Any, ...], RigorousProof]:
    """Every check of a certificate, proved in ball arithmetic, and the proof record.

    Parameters
    ----------
    c : Certificate (or an object with the same attributes)
        Must carry ``rho_k`` (the imposed lower bounds) and ``rho_k_upper``.
    prec : int, optional
        Working precision [bits]; default :data:`DEFAULT_PRECISION`.

    Returns
    -------
    checks : tuple of Check
        In the order and with the keys of the float certificate.
    proof : RigorousProof
    """
    flint = _flint()
    arb = flint.arb
    model = c.model
    tol = c.tolerances
    t0 = time.perf_counter()
    with _precision(prec):
        A, B = plant_enclosure(model, prec=prec)
        struct_ok, struct = _structure(model)
        Mc = _am(c.M_c)
        Mhat, Ep, L, P = _mc_hat(model, Mc)
        V = flint.arb_mat([[P[i, j] for j in range(3, 12)] for i in range(12)])
        D = Mc - A.transpose() * Mc * A
        S9 = V.transpose() * D * V
        stable = _lmin(S9)
        mhat_min = _lmin(Mhat)
        diff = Mc - Mhat
        mc_dist = (_max_abs_lower(diff), _hi(_fro(diff)))
        scale_c = float(np.linalg.eigvalsh(0.5 * (c.M_c + c.M_c.T))[-1])

        # spectral structure: eigenvalues exp(h diag(A)) exactly
        h = arb(float(model.h))
        r = _r_ball(model.h, model.gamma)
        stable_r = (-r).exp()
        for d in model.drag:
            stable_r = stable_r.max((-(arb(float(d)) * h)).exp())
        stable_radius = (_lo(stable_r), _hi(stable_r))

        # controllability: [B, AB, A^2B, A^3B] nonsingular (Hadamard ratio)
        cols = [B]
        for _ in range(3):
            cols.append(A * cols[-1])
        Kal = flint.arb_mat([[cols[p][i, j] for p in range(4) for j in range(3)] for i in range(12)])
        det = Kal.det()
        norms = arb(1)
        for j in range(12):
            s = arb(0)
            for i in range(12):
                s += Kal[i, j] ** 2
            norms *= s.sqrt()
        had = abs(det) / norms
        had_enc = (max(_lo(had), 0.0), _hi(had))

        # kappa, K
        kappa = arb(float(c.kappa))
        G = B.transpose() * Mhat * B
        g_lo, g_hi = _lmax(G)
        kl = (_lo(kappa * arb(g_lo)) if math.isfinite(g_lo) else -math.inf,
              _hi(kappa * arb(g_hi)) if math.isfinite(g_hi) else math.inf)
        Khat = -(B.transpose() * Mhat * A) * kappa
        Kf = _am(c.K)
        k_dev_b = _fro(Kf - Khat) / _fro(Khat)
        k_dev = (max(_lo(k_dev_b), 0.0), _hi(k_dev_b))

        # closed loop: Lyapunov certificate with the float M_q
        Acl = A + B * Khat
        Mq = _am(c.M_q)
        X = Mq - Acl.transpose() * Mq * Acl
        x_lo, _ = _lmin(X)
        mq_lo, mq_hi_min = _lmin(Mq)
        mq_max = _lmax(Mq)
        if x_lo > 0 and mq_lo > 0:
            rho_hi = _hi((1 - arb(x_lo) / arb(mq_max[1])).sqrt())
        else:
            rho_hi = math.inf
        rho_lo = _trace_lower_radius(Acl, 12)
        # Tight enclosure of the eigenvalues (Arb's verified eigensolver, Rump's method); it may fail to
        # isolate them, and the Lyapunov certificate above is an independent proof.
        try:
            eig = flint.acb_mat(Acl).eig()
            r_eig = abs(eig[0])
            for e in eig[1:]:
                r_eig = r_eig.max(abs(e))
            rho_lo, rho_hi = max(rho_lo, _lo(r_eig)), min(rho_hi, _hi(r_eig))
            cl_note = "Lyapunov certificate M_q - Acl' M_q Acl > 0 and Arb's verified eigenvalue enclosure"
        except (ValueError, ArithmeticError):
            cl_note = "upper bound from the Lyapunov certificate M_q - Acl' M_q Acl > 0, lower bound from traces"
        cl_radius = (rho_lo, rho_hi)

        # eq. (Mq) residual and the exact solution
        E = Acl.transpose() * Mq * Acl - Mq + _eye(12)
        e_fro = _hi(_fro(E))
        e2 = (_max_abs_lower(E), e_fro)
        mq_norm = max(1.0, float(np.linalg.eigvalsh(0.5 * (c.M_q + c.M_q.T))[-1]))
        mq_res = (_lo(arb(e2[0]) / mq_norm), _hi(arb(e2[1]) / mq_norm))
        if e_fro < 1 and math.isfinite(mq_max[1]):
            mq_dist = _hi(arb(e_fro) * arb(mq_max[1]) / (1 - arb(e_fro)))
        else:
            mq_dist = math.inf

        # lambda, eq. (lambda eq), with M_q_hat in M_q +- mq_dist
        Y = A.transpose() * Mq * B
        s2 = _lmax(Y.transpose() * Y)
        normA, normB = _fro(A), _fro(B)
        if math.isfinite(mq_dist) and s2[0] >= 0 and math.isfinite(s2[1]):
            spread = normA * normB * arb(mq_dist)
            sig_lo = _lo(arb(s2[0]).sqrt() - spread)
            sig_hi = _hi(arb(s2[1]).sqrt() + spread)
        else:
            sig_lo, sig_hi = -math.inf, math.inf
        lu = arb(float(c.L_u)) if math.isfinite(c.L_u) else arb("nan")
        if mhat_min[0] > 0 and math.isfinite(sig_lo) and lu.is_finite():
            lam_b = 2 * kappa * lu * _iv(max(sig_lo, 0.0), sig_hi) / _iv(mhat_min[0], mhat_min[1]).sqrt()
            lam_enc = (_lo(lam_b), _hi(lam_b))
        else:
            lam_b, lam_enc = arb("nan"), (-math.inf, math.inf)
        if math.isfinite(c.lam) and lam_b.is_finite():
            dev = abs(arb(float(c.lam)) - lam_b) / lam_b
            lam_dev = (max(_lo(dev), 0.0), _hi(dev))
        else:
            lam_dev = (-math.inf, math.inf)

        # eq. (theta)
        Qa, Ra = _am(c.Q), _am(c.R)
        diag_R = bool(np.all(c.R == np.diag(np.diag(c.R))))
        if diag_R:
            T = Qa + Khat.transpose() * Ra * Khat
        else:
            r_hi = _lmax(Ra)[1]
            T = Qa + Khat.transpose() * Khat * arb(r_hi)
        th = _lmax(T)
        q_min, r_min = _lmin(Qa), _lmin(Ra)
        t_matrix = time.perf_counter() - t0

        # thrust margin
        t1 = time.perf_counter()
        lo_seq = np.asarray(c.rho_k, dtype=np.float64)
        hi_seq = np.asarray(c.rho_k_upper, dtype=np.float64)
        rs = rho_star_enclosure(lo_seq, hi_seq, model.h, model.gamma, prec=prec)
        hg = _hgamma(lo_seq, hi_seq, model.h, model.gamma, prec)
        rho_min_enc = (float(np.min(lo_seq)), float(np.min(hi_seq)))
        stored = arb(float(c.bounds.rho_star))
        imp = rs["imposed"]
        rs_margin = (_lo(arb(imp[0]) - stored), _hi(arb(imp[1]) - stored))
        if is_ball(c.polytope):
            l1 = arb(3).sqrt()  # the ball: the cube's corner has norm sqrt(3) u_max
        else:
            rows = np.asarray(c.polytope.rows, dtype=np.float64)
            l1s = []
            for row in rows:
                s = arb(0)
                for v in row:
                    s += abs(arb(float(v)))
                l1s.append(s)
            l1 = l1s[0]
            for s in l1s[1:]:
                l1 = l1.max(s)
        gauge = arb(float(c.u_max)) * l1
        if c.bounds.rho_star > 0:
            cube_margin_b = (stored - gauge) / stored
            cube_val = gauge / stored
            cube = ((_lo(cube_val), _hi(cube_val)), (_lo(cube_margin_b), _hi(cube_margin_b)))
        else:
            cube = ((-math.inf, math.inf), (-math.inf, math.inf))
        lu_um = (arb(float(c.L_u)) * arb(float(c.u_max))) if math.isfinite(c.L_u) else arb("nan")
        lu_enc = (_lo(lu_um), _hi(lu_um)) if lu_um.is_finite() else (-math.inf, math.inf)
        t_rho = time.perf_counter() - t1

    mc_note = (
        "proved for M_c_hat = L' M1 L + P' M_c P: A_d' M_c_hat A_d - M_c_hat = P'(A_d' M_c A_d - M_c)P is exactly 0 "
        f"on E_p and negative definite on ker L (lambda_min of V'(M_c - A_d' M_c A_d)V in [{_fmt(stable[0])}, {_fmt(stable[1])}]); "
        f"||M_c - M_c_hat||_2 in [{_fmt(mc_dist[0])}, {_fmt(mc_dist[1])}]"
    )
    if struct_ok and stable[0] > 0:
        lyap_val = (0.0, 0.0)
    elif struct_ok and stable[1] < 0:  # a direction of increase: refuted
        with _precision(prec):
            W = P.transpose() * (A.transpose() * Mc * A - Mc) * P
            m9 = _sym_mid(S9)
            w, U = np.linalg.eigh(m9)
            y = _am(U[:, 0].reshape(-1, 1))
            x = V * y
            rq = (x.transpose() * W * x)[0, 0] / (x.transpose() * x)[0, 0]
            lyap_val = (_lo(rq / scale_c), _hi(_fro(W) / scale_c))
    else:
        lyap_val = (-math.inf, math.inf)

    th_name = (
        "Theta >= lambda_max(Q + K' R K)" if diag_R
        else "Theta >= lambda_max(Q + lambda_max(R) K' K) (R not diagonal)"
    )
    exact = lambda x: (float(x), float(x))  # noqa: E731
    undefined = "" if c.bounds.rho_star > 0 else "u_max, L_u and lambda are undefined because rho* <= 0"
    checks = (
        _check("spectral_radius", "spectral radius of A_d <= 1", "footnote 1 (marginal stability)",
               exact(1.0) if struct_ok else (-math.inf, math.inf), "<=", 1.0,
               note=("exact: eigenvalues of A_d are e^{h diag(A)}, " + struct) if struct_ok else
               "the model lacks the outer-loop structure the proof uses"),
        _check("unit_semisimple",
               "eigenvalue 1 of A_d semisimple: A_d E_p = E_p, L A_d = L, stable part radius < 1",
               "footnote 1 (marginal stability)",
               stable_radius if struct_ok else (-math.inf, math.inf), "<", 1.0,
               note="value: spectral radius of A_d on ker L, max(e^{-d_i h}, e^{-h/gamma})"),
        _check("controllable", "(A_d, B_d) controllable ([B, AB, A^2B, A^3B] nonsingular, Hadamard ratio)",
               "Theorem 1, Theorem 3", had_enc, ">", 0.0),
        _check("mc_positive_definite", "M_c_hat positive definite (lambda_min)", "eq. (Mc)", mhat_min, ">", 0.0,
               note="M_c_hat, the matrix eq. (Mc) is proved for"),
        _check("mc_lyapunov", "A_d' M_c_hat A_d - M_c_hat <= 0 (lambda_max / lambda_max(M_c))", "eq. (Mc)",
               lyap_val, "<=", 0.0, note=mc_note),
        _check("mc_hat_distance", "the M_c of the MPC is the proved M_c_hat (||M_c - M_c_hat||_2 / lambda_max(M_c))",
               "eq. (Mc)", (_lo(arb(mc_dist[0]) / scale_c), _hi(arb(mc_dist[1]) / scale_c)), "<=", 0.0,
               tolerance=tol.definition),
        _check("kappa_gain", "kappa lambda_max(B_d' M_c_hat B_d) < 1", "eq. (kappa)", kl, "<", 1.0),
        _check("k_definition", "K = -kappa B_d' M_c_hat A_d (relative deviation)", "eq. (smallgain)", k_dev, "<=", 0.0,
               tolerance=tol.definition),
        _check("closed_loop_schur", "A_d + B_d K is Schur (spectral radius)", "eq. (Mq)", cl_radius, "<", 1.0,
               note=cl_note),
        _check("mq_positive_definite", "M_q positive definite (lambda_min)", "eq. (Mq)", (mq_lo, mq_hi_min), ">", 0.0),
        _check("mq_residual", "(A_d+B_d K)' M_q (A_d+B_d K) - M_q = -I (relative residual)", "eq. (Mq)", mq_res,
               "<=", 0.0, tolerance=tol.lyapunov,
               note=f"the exact solution of eq. (Mq) is within {_fmt(mq_dist)} of M_q (2-norm)"),
        _check("q_positive_definite", "Q positive definite (lambda_min)", "Theorem 3", q_min, ">", 0.0),
        _check("r_positive_definite", "R positive definite (lambda_min)", "Theorem 3", r_min, ">", 0.0),
        _check("reference_feasible", "reference feasible: min_k rho(k) > 0", "eqs. (R(t)), (R(k))", rho_min_enc, ">", 0.0),
        _check("hgamma", "h/gamma condition: min_k rho(k+1)/rho(k) > e^{-h/gamma}(1+h/gamma)",
               "eq. (h/gam cons), Theorem 2",
               (hg["margin"][0] + hg["bound"][0], hg["margin"][1] + hg["bound"][1]), ">",
               0.5 * (hg["bound"][0] + hg["bound"][1]),
               margin=hg["margin"],
               note=(f"undecided at k = {_klist(hg['undecided'])}" if hg["undecided"] else "")
               + ("; " if hg["undecided"] and hg["refuted"] else "")
               + (f"refuted at k = {_klist(hg['refuted'])}" if hg["refuted"] else "")),
        _check("rho_star_positive", "rho* > 0 (eq. (R*) on the imposed radii)", "Lemma 4, eq. (R*)", imp, ">", 0.0),
        _check("rho_star_definition", "stored rho* <= eq. (R*) on the imposed radii", "Lemma 4, eq. (R star bound)",
               (float(c.bounds.rho_star),) * 2, "<=", 0.5 * (imp[0] + imp[1]), margin=rs_margin),
        _check("saturation_cube", "saturation cube inside U'' (gauge of its vertex / rho*)", "Theorem 3 proof, Lemma 4",
               cube[0], "<=", 1.0, margin=cube[1], note=undefined),
        _check("lu_umax", "L_u u_max > 1", "Theorem 3", lu_enc, ">", 1.0, note=undefined),
        _check("lambda_definition", "lambda equals eq. (lambda eq) (relative deviation)", "eq. (lambda eq)", lam_dev,
               "<=", 0.0, tolerance=tol.definition,
               note=undefined or f"lambda of eq. (lambda eq) in [{_fmt(lam_enc[0])}, {_fmt(lam_enc[1])}]"),
        _check(
            "theta", th_name, "eq. (theta)", (float(c.theta),) * 2, ">=", 0.5 * (th[0] + th[1]),
            margin=(_lo(arb(float(c.theta)) - arb(th[1])) if math.isfinite(th[1]) else -math.inf,
                    _hi(arb(float(c.theta)) - arb(th[0])) if math.isfinite(th[0]) else math.inf),
        ),
    )
    A_float_dev = float(np.max(np.abs(model.A_d - _mid(A))))
    proof = RigorousProof(
        precision=int(prec),
        structure=struct if struct_ok else "",
        A_d_radius=_max_rad(A),
        A_d_float_deviation=A_float_dev,
        M_c_hat=_mid(Mhat),
        M_c_distance=mc_dist,
        stable_part=stable,
        stable_radius=stable_radius,
        kappa_lambda=kl,
        closed_loop_radius=cl_radius,
        M_q_hat_distance=mq_dist,
        lam=lam_enc,
        theta_min=th,
        rho_star_imposed=imp,
        rho_star_true=rs["true"],
        hgamma_margin=hg["margin"],
        hgamma_bound=hg["bound"],
        hgamma_undecided=hg["undecided"],
        hgamma_refuted=hg["refuted"],
        seconds={"matrices": t_matrix, "rho": t_rho},
    )
    return checks, proof


def _klist(ks: Sequence[int], limit: int = 8) -> str:
    shown = ", ".join(str(k) for k in ks[:limit])
    return shown + (f", ... ({len(ks)} in all)" if len(ks) > limit else "")
