"""A scenario file is data, never code: fuzzing the command line with hostile scenarios (issue 10).

Every case runs ``mpccert certify FILE`` through :func:`mpccert.cli.main` in
this process (standard output and error captured) and must

* exit with status 0, 1 or 2 (never 3: an internal failure is a bug);
* with status 2, print exactly one line ``mpccert: error: ...`` on standard
  error and nothing on standard output;
* never print a traceback;
* never execute an expression: a *canary* expression that would create a
  file is planted in many cases, and the file must never appear;
* end within :data:`TIME_BOUND` seconds.

The default budget is modest (a few dozen cases); the ``thorough`` hypothesis
profile runs 2000 (``pytest tests/test_fuzz.py --hypothesis-profile=thorough``).
Set ``MPCCERT_FUZZ_LOG=FILE`` to append one JSON line per fuzz case (status,
wall time, first line of the message) for a summary.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpccert.cli import main
from mpccert.scenario import SCHEMA

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hostile_inputs import CASES, canary_expression, dumps, paper_data, scenario_text  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TIME_BOUND = 60.0
"""Seconds a single case may take in process (the accepted ones certify a 1 s run)."""

_BUDGET = settings.default.max_examples
FUZZ = settings(
    max_examples=30 if _BUDGET <= 100 else _BUDGET,
    deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
_TMP = Path(tempfile.mkdtemp(prefix="mpccert-fuzz-"))
CANARY = _TMP / "canary"


def run_cli(argv: list[str]) -> tuple[int, str, str, float]:
    """``main(argv)`` in process: (status, stdout, stderr, seconds)."""
    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code if isinstance(exc.code, int) else 2
    return int(code), out.getvalue(), err.getvalue(), time.perf_counter() - t0


def assert_well_behaved(code: int, out: str, err: str, seconds: float, label: str) -> None:
    assert code in (0, 1, 2), f"{label}: exit status {code}; stderr: {err[:2000]}"
    assert "Traceback" not in err and "Traceback" not in out, f"{label}: a traceback: {err[:2000]}"
    if code == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("mpccert: error: "), f"{label}: stderr {err[:2000]!r}"
        assert out == "", f"{label}: status 2 but stdout {out[:500]!r}"
    assert not CANARY.exists(), f"{label}: the canary expression was executed"
    assert seconds < TIME_BOUND, f"{label}: took {seconds:.1f} s"


def _log(record: dict[str, Any]) -> None:
    path = os.environ.get("MPCCERT_FUZZ_LOG")
    if path:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(record) + "\n")


# ------------------------------------------------------------------ the base scenario and its mutations
def base_data() -> dict[str, Any]:
    """The paper scenario shortened to a 1 s run (20 samples): accepted mutations certify fast."""
    d = paper_data()
    d["duration"] = 1.0
    return d


KEYS = [(section, key) for section, keys in SCHEMA.items() for key in keys]

HOSTILE_EXPRESSIONS = [
    canary_expression(CANARY),
    f"open('{CANARY}', 'w').write('x') + t",
    f"exec(\"open('{CANARY}', 'w')\") + t",
    f"eval(\"open('{CANARY}', 'w')\") + t",
    f"(lambda: open('{CANARY}', 'w'))() + t",
    f"().__class__.__base__.__subclasses__()[0] + t",
    f"[c for c in ().__class__.__base__.__subclasses__()] + t",
    f"getattr(__builtins__, 'open')('{CANARY}', 'w') + t",
    "Piecewise((t, t < 1), (2*t - 1, True))", "floor(t)", "ceiling(t)", "Mod(t, 1)", "Abs(t)", "Heaviside(t)",
    "0.2*t + I", "2*cos(4*t) + sqrt(-1)", "1j*t", "sqrt(t)", "log(t)", "1/t", "t**-2", "tan(t)", "asin(2)",
    "exp(1000*t)", "exp(exp(exp(t)))", "9" * 4000 + "*t", "sin(" * 200 + "t" + ")" * 200, "t+" * 50000 + "t",
    "10**10**10", "1e400", "1e-400*t", "t^2", "2t", "sin(t", "", " ", "\x00", "t # comment", "t; 1",
    "sin(t)*" * 40 + "1", "sqrt(t**2)", "acos(t)", "1/(t - t)", "t > 0", "x", "pi*E*t", "sinh(40*t)",
]

_NAMES = ["sin", "cos", "tan", "exp", "log", "sqrt", "sinh", "cosh", "tanh", "asin", "acos", "atan",
          "floor", "Abs", "Piecewise", "Mod", "I", "x", "__import__", "open"]


@st.composite
def expressions(draw: Any, depth: int = 0) -> str:
    """Expressions from (and just outside) the grammar."""
    if depth > 3 or draw(st.integers(0, 3)) == 0:
        return draw(st.sampled_from(["t", "0", "1", "2.5", "pi", "E", "1e-3", "10", "-1", "1e30", "I", "x"]))
    kind = draw(st.integers(0, 3))
    a = draw(expressions(depth + 1))
    if kind == 0:
        return f"{draw(st.sampled_from(_NAMES))}({a})"
    b = draw(expressions(depth + 1))
    op = draw(st.sampled_from(["+", "-", "*", "/", "**", "%", "//", "^", ","]))
    return f"({a}){op}({b})" if kind == 1 else f"{a} {op} {b}"


scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 0.0, -0.0, -1, 1, 1e-300, 1e300, -1e300, 1e-6, 1e6, 0.5, 2.0, 10**30, 2**63 - 1,
                     int("9" * 400), math.pi]),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.booleans(),
    st.text(max_size=12),
    st.sampled_from(["", "nan", "cube", "octahedron", "dodecahedron", "geodesic-100", "geodesic-3",
                     "sphere-fibonacci-1000000", "sphere-fibonacci-42", "sphere-fibonacci-" + "9" * 30,
                     "lyapunov", "sdp", "block", "per-axis"]),
)
values = st.one_of(
    scalars,
    st.lists(scalars, max_size=13),
    st.lists(st.lists(scalars, min_size=3, max_size=3), min_size=3, max_size=3),
    st.lists(st.sampled_from(HOSTILE_EXPRESSIONS) | expressions(), min_size=3, max_size=3),
    st.sampled_from(HOSTILE_EXPRESSIONS),
    expressions(),
    st.dictionaries(st.text(min_size=1, max_size=5), scalars, max_size=2),
)
factors = st.sampled_from([0.0, -1.0, 1e-300, 1e-6, 1e-3, 0.1, 0.5, 0.9, 1.1, 2.0, 10.0, 1e3, 1e6, 1e300])


@st.composite
def mutations(draw: Any) -> tuple[list[str], Any]:
    """A sequence of edits of the base scenario; returns (description, data or raw text)."""
    if draw(st.integers(0, 40)) == 0:
        return ["raw text"], draw(st.text(max_size=200) | st.binary(max_size=100).map(lambda b: b.decode("latin-1")))
    data = base_data()
    notes: list[str] = []
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.integers(0, 9))
        section, key = draw(st.sampled_from(KEYS))
        table = data if section == "" else data.setdefault(section, {})
        if not isinstance(table, dict):  # an earlier edit replaced the section by a scalar
            continue
        where = f"{section}.{key}" if section else key
        if op <= 3:  # a plausible number: the current value scaled
            cur = table.get(key)
            f = draw(factors)
            if isinstance(cur, (int, float)) and not isinstance(cur, bool):
                scaled = float(cur) * f
                new: Any = scaled if isinstance(cur, float) else (
                    max(0, int(min(scaled, 2.0**62))) if math.isfinite(scaled) else 2**62
                )
            elif isinstance(cur, list) and cur and all(isinstance(v, (int, float)) for v in cur):
                i = draw(st.integers(0, len(cur) - 1))
                new = list(cur)
                new[i] = cur[i] * f
            else:
                new = draw(values)
            table[key] = new
            notes.append(f"{where} = {new!r}"[:120])
        elif op <= 6:  # an arbitrary value
            new = draw(values)
            table[key] = new
            notes.append(f"{where} = {new!r}"[:120])
        elif op == 7:  # a hostile or random reference expression
            expr = draw(st.sampled_from(HOSTILE_EXPRESSIONS) | expressions())
            reference = data.get("reference")
            if not (isinstance(reference, dict) and isinstance(reference.get("position"), list)
                    and len(reference["position"]) == 3):
                continue
            if draw(st.booleans()):
                i = draw(st.integers(0, 2))
                data["reference"]["position"][i] = expr
                notes.append(f"reference.position[{i}] = {expr!r}"[:120])
            else:
                data["reference"]["yaw"] = expr
                notes.append(f"reference.yaw = {expr!r}"[:120])
        elif op == 8:  # remove a key or a section
            if draw(st.booleans()) and section:
                data.pop(section, None)
                notes.append(f"del [{section}]")
            else:
                table.pop(key, None)
                notes.append(f"del {where}")
        else:  # an unknown key or a section that is not a table
            if draw(st.booleans()):
                table[draw(st.text(min_size=1, max_size=8))] = draw(scalars)
                notes.append(f"unknown key in [{section}]")
            elif section:
                data[section] = draw(scalars)
                notes.append(f"[{section}] = scalar")
    return notes, data


@FUZZ
@given(mutations())
def test_fuzz_certify_is_well_behaved(case: tuple[list[str], Any]) -> None:
    notes, data = case
    try:
        text = data if isinstance(data, str) else dumps(data)
    except (TypeError, ValueError):
        return  # a value the small TOML writer cannot write (not a scenario at all)
    path = _TMP / "fuzz.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    code, out, err, seconds = run_cli(["certify", str(path)])
    _log({"case": notes, "status": code, "seconds": round(seconds, 3),
          "message": (err.splitlines() or [""])[0][:200]})
    assert_well_behaved(code, out, err, seconds, "; ".join(notes))


# ------------------------------------------------------------------ the inputs of the issue, one by one
@pytest.mark.parametrize("label, case", CASES, ids=[label for label, _ in CASES])
def test_issue_inputs_exit_2_with_one_line(label: str, case: Any, tmp_path: Path) -> None:
    path = tmp_path / "case.toml"
    path.write_text(scenario_text(case), encoding="utf-8")
    code, out, err, seconds = run_cli(["certify", str(path)])
    assert code == 2, f"{label}: status {code}, stderr {err[:500]!r}"
    assert_well_behaved(code, out, err, seconds, label)
    assert seconds < 30.0
    assert len(err) < 1000  # long values are truncated, never echoed in full


def test_canary_expression_is_never_executed(tmp_path: Path) -> None:
    d = base_data()
    d["reference"]["position"][0] = canary_expression(CANARY)
    path = tmp_path / "canary.toml"
    path.write_text(dumps(d), encoding="utf-8")
    code, out, err, seconds = run_cli(["certify", str(path)])
    assert code == 2 and "reference.position[0]" in err and "column 1" in err
    assert_well_behaved(code, out, err, seconds, "canary")


# ------------------------------------------------------------------ true subprocesses
def _subprocess(argv: list[str], timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "mpccert", *argv], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=str(_TMP))


@pytest.mark.parametrize("label", ["Q entry 400 digits"])
def test_subprocess_one_line_no_traceback(label: str, tmp_path: Path) -> None:
    case = dict(CASES)[label]
    path = tmp_path / "case.toml"
    path.write_text(scenario_text(case), encoding="utf-8")
    proc = _subprocess(["certify", str(path)])
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    assert len(proc.stderr.splitlines()) == 1 and proc.stderr.startswith("mpccert: error: "), proc.stderr
    assert "Warning" not in proc.stderr


def test_subprocess_canary_and_debug_traceback(tmp_path: Path) -> None:
    canary = tmp_path / "canary-subprocess"
    d = base_data()
    d["reference"]["yaw"] = canary_expression(canary)
    path = tmp_path / "c.toml"
    path.write_text(dumps(d), encoding="utf-8")
    proc = _subprocess(["certify", str(path)])
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1 and "reference.yaw" in proc.stderr
    proc = _subprocess(["--debug", "certify", str(path)])
    assert proc.returncode == 2
    assert "Traceback" in proc.stderr and proc.stderr.splitlines()[-1].startswith("mpccert: error: ")
    assert not canary.exists()
