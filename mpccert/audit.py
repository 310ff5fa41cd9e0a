r"""Property-based audit of a certificate: the paper's claims, tried on many examples.

:func:`~mpccert.certificate.certify` checks the *hypotheses* of the paper for
a design.  :func:`audit` checks its *conclusions*: for the design's own
matrices and radii it draws states, inputs and sample indices with the
constructive strategies of :mod:`mpccert.strategies`, lets hypothesis search
for a counterexample to each claim of :data:`CLAIMS` (targeting the smallest
margin where that helps, then shrinking any counterexample it finds), and
reports per claim how many examples were tried, whether a counterexample
exists, the worst margin seen and the smallest counterexample.

The claims themselves, one margin function per statement of the paper, are
in :mod:`mpccert.claims` (their names are also importable from here).
Nothing here prints but :func:`format_table`'s string; the ``mpccert audit``
command (:mod:`mpccert.cli`) prints it.  The audit needs ``hypothesis``
(``pip install 'mpccert[audit]'``).

Examples
--------
>>> import mpccert
>>> from mpccert.audit import audit
>>> results = audit(mpccert.paper_scenario(), examples=20, claims=["theorem1", "lemma4"])
>>> [(r.key, r.counterexamples) for r in results]
[('theorem1', 0), ('lemma4', 0)]
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
import numpy.typing as npt

from .ball import is_ball
from .certificate import Certificate
from .claims import *  # noqa: F401,F403 - the margins (claims.__all__), re-exported for code written against mpccert.audit
from .claims import DEFAULT_RTOL
from .errors import InvalidParameterError, MpcCertError
from .layout import ACCELERATION, FILTER

__all__ = ["ClaimResult", "CLAIMS", "audit", "format_table"]

FloatArray = npt.NDArray[np.float64]


# ======================================================================
# the audit
# ======================================================================
@dataclass(frozen=True)
class ClaimResult:
    """The outcome of auditing one claim.

    Attributes
    ----------
    key : str
        Short identifier (see :data:`CLAIMS`).
    claim : str
        The statement and its place in the paper.
    examples : int
        Individual examples evaluated (states, inputs, runs), in generation
        and, after a counterexample, in shrinking.  A hypothesis case checks
        a batch of up to 16 examples for the cheap claims, so this can
        exceed the budget.
    counterexamples : int
        Examples that violated the claim: 0, or at least 1 (after the first
        one hypothesis only shrinks, so this is not a rate).
    worst_margin : float
        The smallest margin seen (negative when violated; NaN when nothing
        could be evaluated).
    example : dict or None
        The smallest counterexample hypothesis shrank to, JSON-ready.
    skipped : int
        Examples that could not be evaluated (only the closed-loop claim:
        a run without two consecutive optimal solves), and pairs skipped.
    note : str
        Why the claim was not evaluated, or other remarks ("" if none).
    """

    key: str
    claim: str
    examples: int
    counterexamples: int
    worst_margin: float
    example: dict[str, Any] | None
    skipped: int = 0
    note: str = ""

    @property
    def holds(self) -> bool:
        """No counterexample was found."""
        return self.counterexamples == 0

    def to_dict(self) -> dict[str, Any]:
        """``{"claim", "examples", "counterexamples", "worst_margin", "example"}``, JSON-ready."""
        wm = self.worst_margin
        return {
            "claim": self.claim,
            "examples": self.examples,
            "counterexamples": self.counterexamples,
            "worst_margin": wm if math.isfinite(wm) else None,
            "example": self.example,
        }


def _vec(v: Any) -> list[float]:
    return [float(t) for t in np.asarray(v, dtype=np.float64).ravel()]


class _Context:
    """What the margin functions need from one certificate, computed once."""

    def __init__(self, cert: Certificate, *, rtol: float, scale: tuple[float, float], mpc_steps: int) -> None:
        self.cert = cert
        self.rtol = rtol
        self.scale = scale
        self.mpc_steps = mpc_steps
        self.model = cert.model
        self.P = cert.polytope
        self.r = cert.model.h_over_gamma
        self.rho = np.asarray(cert.rho_k, dtype=np.float64)
        self.has_gain = bool(cert.u_max > 0 and math.isfinite(cert.lam) and math.isfinite(cert.theta))
        self._mpc: Any = None
        self.mpc_error = ""

    def mpc(self) -> Any:
        if self._mpc is None and not self.mpc_error:
            from .mpc import TrackingMPC

            try:
                self._mpc = TrackingMPC(self.cert)
            except MpcCertError as exc:
                self.mpc_error = str(exc)
        return self._mpc


@dataclass(frozen=True)
class _Claim:
    key: str
    claim: str
    strategy: Callable[[_Context], Any]
    margin: Callable[[_Context, Any], Any]
    to_json: Callable[[Any], dict[str, Any]]
    needs_gain: bool = False
    closed_loop: bool = False
    batch: int = 1  # >1: lists of up to batch examples; 0: the strategy draws lists itself
    targeted: bool = True


def _random_states(seed: int, n: int, scale: tuple[float, float]) -> list[FloatArray]:
    """``n`` states with uniform directions and log-uniform norms, from a numpy generator."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 12))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = np.exp(rng.uniform(math.log(scale[0]), math.log(scale[1]), size=n))
    return list(d * r[:, None])


def _s_theorem1(c: _Context) -> Any:
    """Batches: up to 8 shrinkable hypothesis states plus 16 i.i.d. states from a drawn seed.

    hypothesis favours simple floats (0, +-1, bounds), which is what makes its
    counterexamples readable but leaves thin violating sets (e.g. lambda/100,
    a few per cent of directions at ||x|| ~ 10) rarely hit; the seeded batch
    adds unbiased coverage, and shrinking still simplifies the seed and list.
    """
    from hypothesis import strategies as st

    from .strategies import states

    return st.builds(
        lambda xs, seed: xs + _random_states(seed, 16, c.scale),
        st.lists(states(*c.scale), min_size=1, max_size=8),
        st.integers(0, 2**32 - 1),
    )


def _s_lemma1(c: _Context) -> Any:
    from hypothesis import strategies as st

    from .strategies import points_in_polytope, sample_index

    @st.composite
    def draw(d: Any) -> tuple[int, FloatArray, FloatArray, FloatArray, float]:
        k = d(sample_index(c.cert, c.rho.size - 1), label="k")
        pts = points_in_polytope(c.P, float(c.rho[k]))
        return k, d(pts, label="a_d"), d(pts, label="eta"), d(pts, label="u"), d(st.floats(0.0, c.model.h), label="tau")

    return draw()


def _s_next(c: _Context) -> Any:
    """(k, a_d, eta, target) with a_d, eta in rho(k) P and target in rho(k+1) P."""
    from hypothesis import strategies as st

    from .strategies import points_in_polytope, sample_index

    @st.composite
    def draw(d: Any) -> tuple[int, FloatArray, FloatArray, FloatArray]:
        k = d(sample_index(c.cert, c.rho.size - 2), label="k")
        now = points_in_polytope(c.P, float(c.rho[k]))
        return k, d(now, label="a_d"), d(now, label="eta"), d(points_in_polytope(c.P, float(c.rho[k + 1])), label="target")

    return draw()


def _s_pair(c: _Context) -> Any:
    from .strategies import admissible_states

    return admissible_states(c.cert, scale_min=c.scale[0], scale_max=c.scale[1])


def _s_unit(c: _Context) -> Any:
    from .strategies import points_in_polytope

    return points_in_polytope(c.P, 1.0)


def _s_cube(c: _Context) -> Any:
    from hypothesis import strategies as st

    coordinate = st.one_of(st.sampled_from([-1.0, 1.0]), st.floats(-1.0, 1.0))  # corners half the time
    return st.lists(coordinate, min_size=3, max_size=3).map(lambda v: c.cert.u_max * np.array(v))


def _mpc_start_states(c: _Context, draw_pair: Callable[[Any, float], tuple[FloatArray, FloatArray]]) -> Any:
    """The closed-loop claim's starting states ``(k0, x)``; ``draw_pair(draw, rho)`` draws a_d, eta in the set at rho."""
    from hypothesis import strategies as st

    from .strategies import states

    mpc = c.mpc()
    last = max(0, mpc.steps - 2)

    @st.composite
    def draw(d: Any) -> tuple[int, FloatArray]:
        k = d(st.integers(0, last), label="k0")
        x = np.empty(12)
        x[:6] = d(states(1e-2, 1e2, dim=6), label="p~, v~")
        x[ACCELERATION], x[FILTER] = draw_pair(d, float(c.rho[k]))
        return k, x

    return draw()


def _s_mpc(c: _Context) -> Any:
    from .strategies import points_in_polytope

    def pair(d: Any, rho: float) -> tuple[FloatArray, FloatArray]:
        pts = points_in_polytope(c.P, rho)
        return d(pts, label="a_d"), d(pts, label="eta")

    return _mpc_start_states(c, pair)


def _s_mpc_ball(c: _Context) -> Any:
    from .ball_claims import ball_state_pairs

    return _mpc_start_states(c, lambda d, rho: d(ball_state_pairs(rho), label="a_d, eta"))


def _m_theorem1(c: _Context, x: FloatArray) -> float:
    return theorem1_margin(c.cert, x, rtol=c.rtol)


def _m_terminal(c: _Context, x: FloatArray) -> float:
    return terminal_decrease_margin(c.cert, x, rtol=c.rtol)


def _m_lemma1(c: _Context, ex: Any) -> float:
    k, a_d, eta, u, tau = ex
    return intersample_margin(c.model, c.P, float(c.rho[k]), a_d, eta, u, tau=[tau], rtol=c.rtol)


def _input_for(c: _Context, a_d: FloatArray, eta: FloatArray, target: FloatArray, which: str) -> FloatArray:
    """The input that steers a_d (or eta) exactly to ``target``, from the exact B_d."""
    x = np.zeros(12)
    x[ACCELERATION], x[FILTER] = a_d, eta
    rows = ACCELERATION if which == "a_d" else FILTER
    free = (c.model.A_d @ x)[rows]
    gain = float(c.model.B_d[rows.start, 0])  # B_d's a_d (eta) block is (1-alpha-beta) I ((1-alpha) I)
    return (target - free) / gain


def _m_lemma2(c: _Context, ex: Any) -> float:
    k, a_d, eta, target = ex
    u = _input_for(c, a_d, eta, target, "a_d")
    return lemma2_margin(c.model, c.P, a_d, eta, u, float(c.rho[k + 1]), rtol=c.rtol)


def _m_lemma3(c: _Context, ex: Any) -> float:
    k, _, eta, target = ex
    u = _input_for(c, np.zeros(3), eta, target, "eta")
    return lemma3_margin(c.model, c.P, eta, u, float(c.rho[k + 1]), rtol=c.rtol)


def _m_theorem2(c: _Context, ex: Any) -> float:
    k, x = ex
    return input_set_margin(c.P, x[ACCELERATION], x[FILTER], float(c.rho[k]), float(c.rho[k + 1]), c.r, rtol=c.rtol)


def _m_lemma4(c: _Context, ex: Any) -> float:
    k, x = ex
    return lemma4_margin(
        c.P, x[ACCELERATION], x[FILTER], float(c.rho[k]), float(c.rho[k + 1]), c.r, c.cert.rho_star, rtol=c.rtol
    )


def _m_ball(c: _Context, u: FloatArray) -> float:
    return ball_margin(c.P, u, rtol=c.rtol)


def _m_cube(c: _Context, u: FloatArray) -> float:
    return cube_margin(c.P, u, rho=c.cert.rho_star, rtol=c.rtol)


def _m_fallback(c: _Context, ex: Any) -> float:
    k, x = ex
    return fallback_margin(c.cert, k, x, rtol=c.rtol)


def _m_mpc(c: _Context, ex: Any) -> tuple[float, int]:
    k, x = ex
    mpc = c.mpc()
    steps = min(c.mpc_steps, mpc.steps - k)
    return mpc_decrease_margin(mpc, k, x, steps)


def _j_x(x: Any) -> dict[str, Any]:
    return {"x": _vec(x)}


def _j_kx(ex: Any) -> dict[str, Any]:
    return {"k": int(ex[0]), "x": _vec(ex[1])}


def _j_lemma1(ex: Any) -> dict[str, Any]:
    k, a_d, eta, u, tau = ex
    return {"k": int(k), "a_d": _vec(a_d), "eta": _vec(eta), "u": _vec(u), "tau": float(tau)}


def _j_next(ex: Any) -> dict[str, Any]:
    k, a_d, eta, target = ex
    return {"k": int(k), "a_d": _vec(a_d), "eta": _vec(eta), "target": _vec(target)}


def _j_u(u: Any) -> dict[str, Any]:
    return {"u": _vec(u)}


def _j_mpc(ex: Any) -> dict[str, Any]:
    return {"k0": int(ex[0]), "x0": _vec(ex[1])}


CLAIMS: tuple[_Claim, ...] = (
    _Claim("theorem1", "W(A x + B sat(K x)) - W(x) <= -|x|^2 for every x [Theorem 1, eqs. (LyapFunc), (lambda eq)]",
           _s_theorem1, _m_theorem1, _j_x, needs_gain=True, batch=0, targeted=False),
    _Claim("lemma1", "a_d(t) stays in rho_0|k P on [t_k, t_k+1] for a_d, eta, u in U_0|k [Lemma 1, Appendix A]",
           _s_lemma1, _m_lemma1, _j_lemma1, batch=4),
    _Claim("lemma2", "rho~- <= F u <= rho~+ puts a_d(k+1) in U_i+1|k [Lemma 2, eq. (R tilda +-)]",
           _s_next, _m_lemma2, _j_next, batch=8),
    _Claim("lemma3", "rho-- <= F u <= rho-+ puts eta(k+1) in U_i+1|k [Lemma 3, eq. (R bar +-)]",
           _s_next, _m_lemma3, _j_next, batch=8),
    _Claim("theorem2", "U'_i|k is non-empty for a_d, eta in U_i|k [Theorem 2, eq. (input set irregular dodecahedron)]",
           _s_pair, _m_theorem2, _j_kx),
    _Claim("lemma4", "U'' = rho* P lies in U'_i|k for a_d, eta in U_i|k [Lemma 4, eqs. (R*), (R star bound)]",
           _s_pair, _m_lemma4, _j_kx, needs_gain=True, batch=8),
    _Claim("inscribed", "P lies in the unit ball, so U_i|k lies in ||a_d|| <= rho [eq. (TV cons coupled), Remark 1]",
           _s_unit, _m_ball, _j_u, batch=16),
    _Claim("cube", "the saturation cube [-u_max, u_max]^3 lies in U'' = rho* P [Theorem 3, Appendix F]",
           _s_cube, _m_cube, _j_u, needs_gain=True, batch=16),
    _Claim("fallback", "sat(K x) lies in U'_0|k for a_d, eta in U_0|k [Theorem 3, Appendix F, Lemma 4]",
           _s_pair, _m_fallback, _j_kx, needs_gain=True, batch=8),
    _Claim("terminal", "V(A x + B sat(K x)) - V(x) <= -(x'Qx + sat(Kx)'R sat(Kx)) [Theorem 3, eq. (theta), Appendix F]",
           _s_theorem1, _m_terminal, _j_x, needs_gain=True, batch=0, targeted=True),
    _Claim("closed_loop", "J*(x_k+1) - J*(x_k) <= -stage(x_k, u_k) + 1e-6 J* + 1e-8 along MPC runs [Theorem 3]",
           _s_mpc, _m_mpc, _j_mpc, needs_gain=True, closed_loop=True),
)
"""The audited claims, in the order of the paper."""


def _ball_claims() -> dict[str, _Claim]:
    """The claims for a certificate on the ball (:data:`mpccert.ball_claims.BALL_CLAIMS`), by key.

    The set-dependent claims get the ball's strategies and margins; the
    closed-loop claim keeps its margin and draws its starting states in the
    ball; Theorem 1 and the terminal decrease do not involve the set.
    """
    from dataclasses import replace

    from .ball_claims import BALL_CLAIMS

    as_json = {"lemma1": _j_lemma1, "next": _j_next, "kx": _j_kx, "u": _j_u}
    out = {key: _Claim(key, claim, strategy, margin, as_json[kind], needs_gain=needs, batch=batch)
           for key, claim, strategy, margin, kind, needs, batch in BALL_CLAIMS}
    closed = next(c for c in CLAIMS if c.key == "closed_loop")
    out["closed_loop"] = replace(closed, strategy=_s_mpc_ball)
    return out


def _batched(strategy: Any, size: int) -> Any:
    """``size`` > 1: lists of 1 .. size examples (one hypothesis case checks them all).

    ``size`` 1: single examples; 0: the strategy draws its own batches (lists).
    """
    if size <= 1:
        return strategy
    from hypothesis import strategies as st

    return st.lists(strategy, min_size=1, max_size=size)


class _Violation(Exception):
    """Raised inside the hypothesis test when a margin is negative."""


def _run_claim(spec: _Claim, ctx: _Context, budget: int, seed: int) -> ClaimResult:
    from hypothesis import HealthCheck, Phase, Verbosity, given, settings, target
    from hypothesis import seed as hseed
    from hypothesis.errors import FlakyFailure

    stats: dict[str, Any] = {"n": 0, "bad": 0, "worst": math.inf, "last": None, "skipped": 0}

    def evaluate(example: Any) -> float:
        out = spec.margin(ctx, example)
        if isinstance(out, tuple):
            m, skipped = out
            stats["skipped"] += skipped
        else:
            m = out
        stats["n"] += 1
        if not math.isfinite(m):
            stats["skipped"] += 1
        return float(m)

    def test(examples: Any) -> None:
        batch = examples if spec.batch != 1 else [examples]
        margins = [evaluate(e) for e in batch]
        finite = [(m, i) for i, m in enumerate(margins) if math.isfinite(m)]
        if not finite:
            return
        m, i = min(finite)
        stats["worst"] = min(stats["worst"], m)
        if spec.targeted:
            target(-m, label="minus margin")
        if m < 0:
            stats["bad"] += 1
            stats["last"] = batch[i]
            raise _Violation()

    phases = [Phase.explicit, Phase.generate, Phase.target]
    if not spec.closed_loop:  # shrinking a closed-loop counterexample costs hundreds of MPC runs
        phases.append(Phase.shrink)
    run = settings(
        max_examples=budget, derandomize=False, database=None, deadline=None, print_blob=False,
        report_multiple_bugs=False, suppress_health_check=list(HealthCheck), verbosity=Verbosity.quiet,
        phases=phases,
    )(given(_batched(spec.strategy(ctx), spec.batch))(test))
    run = hseed(seed)(run)
    try:
        run()
    except (_Violation, FlakyFailure):
        pass
    worst = stats["worst"] if math.isfinite(stats["worst"]) else math.nan
    example = spec.to_json(stats["last"]) if stats["last"] is not None else None
    return ClaimResult(spec.key, spec.claim, stats["n"], stats["bad"], worst, example, stats["skipped"])


def audit(
    subject: Any,
    *,
    examples: int = 200,
    seed: int = 0,
    mpc_examples: int | None = None,
    mpc_steps: int = 20,
    scale: tuple[float, float] = (1e-3, 1e3),
    rtol: float = DEFAULT_RTOL,
    claims: Sequence[str] | None = None,
) -> tuple[ClaimResult, ...]:
    r"""Search for counterexamples to the paper's claims on a certificate.

    Parameters
    ----------
    subject : Certificate or Scenario
        A certificate, or a scenario whose ``certify()`` (its own polytope,
        e.g. the C-MPC dodecahedron) is audited.
    examples : int, optional
        Budget per claim: hypothesis cases (``max_examples``), default 200.
        Each case of a cheap claim checks a batch of up to 16 examples (up
        to 4 for Lemma 1, 8 for the claims with an input set, 1 for Theorem
        2, whose margin is a linear program); the closed-loop claim has its
        own budget.
    seed : int, optional
        Seed of the search; the audit is reproducible for a given seed.
    mpc_examples : int, optional
        Budget of the closed-loop claim, each example an ``mpc_steps``-step
        MPC run; default ``max(2, examples // 20)``.
    mpc_steps : int, optional
        Length of each closed-loop run, default 20.
    scale : (float, float), optional
        Range of :math:`\|x\|` (and of :math:`\|(\tilde p, \tilde v)\|`) for
        the global claims; default 1e-3 … 1e3.
    rtol : float, optional
        Round-off allowance of the margins, :data:`DEFAULT_RTOL`.
    claims : sequence of str, optional
        Keys of :data:`CLAIMS` to audit; default all.

    Returns
    -------
    tuple of ClaimResult
        One per claim, in the order of :data:`CLAIMS`.  A claim that needs
        the saturation level (:math:`\rho^* > 0`) on a certificate that has
        none, or an MPC that cannot be built, is returned with
        ``examples = 0`` and a ``note``.

    Raises
    ------
    InvalidParameterError
        For a bad budget, an unknown claim key or a subject that is neither.
    """
    from .scenario import Scenario

    if isinstance(subject, Scenario):
        cert = subject.certify()
    elif isinstance(subject, Certificate):
        cert = subject
    else:
        raise InvalidParameterError(
            f"subject must be a Certificate or a Scenario; got {type(subject).__name__}."
        )
    try:
        import hypothesis  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise InvalidParameterError(
            "the audit needs hypothesis: pip install 'mpccert[audit]' (or pip install hypothesis)."
        ) from exc
    for name, value in (("examples", examples), ("mpc_steps", mpc_steps)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InvalidParameterError(f"{name} must be a positive integer; got {value!r}.")
    if mpc_steps < 2:
        raise InvalidParameterError(f"mpc_steps must be >= 2 (a decrease compares two steps); got {mpc_steps}.")
    n_mpc = max(2, int(examples) // 20) if mpc_examples is None else mpc_examples
    if isinstance(n_mpc, bool) or not isinstance(n_mpc, (int, np.integer)) or n_mpc < 1:
        raise InvalidParameterError(f"mpc_examples must be a positive integer; got {mpc_examples!r}.")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InvalidParameterError(f"seed must be an integer; got {seed!r}.")
    lo, hi = (float(v) for v in scale)
    if not (0 < lo <= hi and math.isfinite(hi)):
        raise InvalidParameterError(f"scale must be (lo, hi) with 0 < lo <= hi; got {scale!r}.")
    if not (math.isfinite(rtol) and rtol >= 0):
        raise InvalidParameterError(f"rtol must be a non-negative number; got {rtol!r}.")
    known = [c.key for c in CLAIMS]
    wanted = known if claims is None else list(claims)
    unknown = sorted(set(wanted) - set(known))
    if unknown:
        raise InvalidParameterError(f"unknown claim(s) {unknown}; known: {known}.")
    if cert.rho_k.size < 2:
        raise InvalidParameterError("the certificate has fewer than two radii rho(k): nothing to audit.")

    ctx = _Context(cert, rtol=float(rtol), scale=(lo, hi), mpc_steps=int(mpc_steps))
    on_ball = is_ball(cert.polytope)
    table = _ball_claims() if on_ball else {}
    out = []
    for spec in CLAIMS:
        if spec.key not in wanted:
            continue
        spec = table.get(spec.key, spec)
        note = ""
        if on_ball and spec.key == "inscribed":
            from .citations import cite

            note = f"not applicable: the set is the ball ||a_d|| <= rho itself ({cite('TV cons coupled')})"
        if spec.needs_gain and not ctx.has_gain:
            note = "not applicable: rho* <= 0, so there is no saturation level (repair the h/gamma condition)"
        elif spec.closed_loop and (ctx.mpc() is None or ctx.mpc().steps < 2):
            note = f"not applicable: the MPC cannot be run ({ctx.mpc_error or 'fewer than two steps'})"
        if note:
            out.append(ClaimResult(spec.key, spec.claim, 0, 0, math.nan, None, 0, note))
            continue
        budget = int(n_mpc) if spec.closed_loop else int(examples)
        out.append(_run_claim(spec, ctx, budget, int(seed)))
    return tuple(out)


# ======================================================================
# command line
# ======================================================================
def format_table(results: Sequence[ClaimResult]) -> str:
    """The audit as a plain-text table, one row per claim, then the counterexamples."""
    rows = [(r.claim, str(r.examples), str(r.counterexamples),
             "n/a" if not math.isfinite(r.worst_margin) else f"{r.worst_margin:.3e}") for r in results]
    head = ("claim", "examples", "counterexamples", "worst margin")
    w = [max(len(head[i]), *(len(row[i]) for row in rows)) for i in range(4)]
    lines = [f"{head[0]:<{w[0]}}  {head[1]:>{w[1]}}  {head[2]:>{w[2]}}  {head[3]:>{w[3]}}",
             "-" * (sum(w) + 6)]
    for row in rows:
        lines.append(f"{row[0]:<{w[0]}}  {row[1]:>{w[1]}}  {row[2]:>{w[2]}}  {row[3]:>{w[3]}}")
    for r in results:
        if r.note:
            lines.append(f"note [{r.key}]: {r.note}")
        elif r.skipped:
            lines.append(f"note [{r.key}]: {r.skipped} step pair(s) skipped (solve not optimal)")
    bad = [r for r in results if r.counterexamples]
    lines.append("")
    lines.append("Margins are relative slacks including a round-off allowance; negative means violated.")
    if bad:
        lines.append(f"{len(bad)} claim(s) with a counterexample (smallest found):")
        for r in bad:
            lines.append(f"  {r.key}: {json.dumps(r.example)}")
    else:
        lines.append("No counterexample found.")
    return "\n".join(lines)
