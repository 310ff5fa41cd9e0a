"""Hostile and malformed scenarios (issue 10), shared by the fuzz tests and a measurement script.

``python tests/hostile_inputs.py [OUT.json]`` runs every case of :data:`CASES`
through ``python -m mpccert certify FILE`` in a subprocess and prints its
exit status, wall time, peak memory (``ru_maxrss`` of the child) and the
first line of standard error.
"""

from __future__ import annotations

import copy
import math
import sys
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Callable

CANARY_NAME = "mpccert-canary-created"


def paper_data() -> dict[str, Any]:
    """The bundled paper scenario as TOML-shaped data (a fresh copy)."""
    text = resources.files("mpccert").joinpath("data", "paper.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        out = ['"']
        for ch in v:
            if ch in '"\\':
                out.append("\\" + ch)
            elif ord(ch) < 0x20 or ord(ch) == 0x7F:
                out.append(f"\\u{ord(ch):04x}")
            else:
                out.append(ch)
        out.append('"')
        return "".join(out)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_key(k: str) -> str:
    return k if k and all(c.isalnum() or c in "_-" for c in k) else _toml_value(k)


def dumps(data: dict[str, Any]) -> str:
    """A small TOML writer (top-level keys, then one table per dict value)."""
    lines = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{_toml_key(k)}]")
            lines.extend(f"{_toml_key(kk)} = {_toml_value(vv)}" for kk, vv in v.items())
    return "\n".join(lines) + "\n"


def canary_expression(path: Path) -> str:
    """A Python expression that creates ``path`` if it is ever executed."""
    return f"__import__('os').system('touch {path}') + 2*cos(4*t)"


def _set(dotted: str, value: Any) -> Callable[[dict[str, Any]], None]:
    section, _, key = dotted.rpartition(".")

    def apply(d: dict[str, Any]) -> None:
        (d if not section else d.setdefault(section, {}))[key] = value

    return apply


def _pos(i: int, expr: str) -> Callable[[dict[str, Any]], None]:
    def apply(d: dict[str, Any]) -> None:
        d["reference"]["position"][i] = expr

    return apply


BIG = int("9" * 400)

#: (label, mutation of the paper data or raw file text); every case must exit 2.
CASES: list[tuple[str, Any]] = [
    ("import system", _pos(0, "__import__('os').system('echo pwned') + 2*cos(4*t)")),
    ("exec", _pos(0, "exec('x = 1') + t")),
    ("eval", _pos(0, "eval('1') + t")),
    ("lambda", _pos(0, "(lambda: 1)() + t")),
    ("open write", _pos(0, "open('mpccert-pwned', 'w').write('x') + t")),
    ("import subprocess", _pos(0, "__import__('subprocess') + t")),
    ("subclasses", _pos(0, "().__class__.__base__.__subclasses__() + t")),
    ("duration 1e300", _set("duration", 1e300)),
    ("horizon 10**30", _set("outer_loop.horizon", 10**30)),
    ("h 1e-300", _set("outer_loop.h", 1e-300)),
    ("horizon 2**63-1", _set("outer_loop.horizon", 2**63 - 1)),
    ("Q entry 400 digits", lambda d: d["outer_loop"]["Q"].__setitem__(0, BIG)),
    ("T_max 400 digits", _set("vehicle.T_max", BIG)),
    ("duration 400 digits", _set("duration", BIG)),
    ("position 4000 nines", _pos(0, "9" * 4000 + "*t")),
    ("floor", _pos(0, "floor(t)")),
    ("ceiling", _pos(0, "ceiling(t)")),
    ("Mod", _pos(0, "Mod(t, 1)")),
    ("sin nested 200", _pos(0, "sin(" * 200 + "t" + ")" * 200)),
    ("h 1e-6", _set("outer_loop.h", 1e-6)),
    ("duration 1e6", _set("duration", 1e6)),
    ("geodesic-100", _set("outer_loop.polytope", "geodesic-100")),
    ("geodesic-1000", _set("outer_loop.polytope", "geodesic-1000")),
    ("sphere-fibonacci-1000000", _set("outer_loop.polytope", "sphere-fibonacci-1000000")),
    ("sphere-fibonacci-100000", _set("outer_loop.polytope", "sphere-fibonacci-100000")),
    ("sphere-fibonacci-30 nines", _set("outer_loop.polytope", "sphere-fibonacci-" + "9" * 30)),
    ("Piecewise velocity jump", _pos(0, "Piecewise((t, t < 1), (2*t - 1, True))")),
    ("Abs", _pos(0, "Abs(t - 1)")),
    ("Heaviside", _pos(0, "Heaviside(t - 1)")),
    ("complex constant sqrt(-1)", _pos(0, "2*cos(4*t) + sqrt(-1)")),
    ("complex yaw I", _set("reference.yaw", "0.2*t + I")),
    ("yaw sqrt(t)", _set("reference.yaw", "sqrt(t)")),
    ("100 kB expression", _pos(0, "t+" * 50000 + "t")),
    ("gamma 1e-300", _set("outer_loop.gamma", 1e-300)),
    ("kappa_fraction 1e-300", _set("certificate.kappa_fraction", 1e-300)),
    ("h 25", _set("outer_loop.h", 25.0)),
    ("h nan", _set("outer_loop.h", float("nan"))),
    ("T_max inf", _set("vehicle.T_max", float("inf"))),
    ("drag string", _set("vehicle.drag", "fast")),
    ("garbage file", "\x00\x01 not toml ]]"),
    ("missing section", lambda d: d.pop("outer_loop")),
    ("substeps huge", _set("simulation.substeps", 10**9)),
    ("inner k negative", _set("inner_loop.k", [-1.0, 5.0, 5.5])),
    ("J not PD", _set("vehicle.J", [1.0, -1.0, 1.0])),
    ("initial_position nan", _set("simulation.initial_position", [float("nan"), 0.0, 0.0])),
]


def scenario_text(case: Any) -> str:
    """The TOML text of a case of :data:`CASES`."""
    if isinstance(case, str):
        return case
    data = paper_data()
    case(data)
    return dumps(data)


def _measure(argv: list[str], timeout: float = 120.0) -> dict[str, Any]:
    """Run ``python -m mpccert *argv`` under ``/usr/bin/time`` (peak resident memory of the child)."""
    import os
    import subprocess
    import tempfile
    import time

    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1]), "OPENBLAS_NUM_THREADS": "1"}
    with tempfile.NamedTemporaryFile(suffix=".time") as tf:
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(["/usr/bin/time", "-f", "%M", "-o", tf.name, sys.executable, "-m", "mpccert", *argv],
                                  capture_output=True, text=True, timeout=timeout, env=env)
            code, err = proc.returncode, proc.stderr
        except subprocess.TimeoutExpired:
            code, err = None, "TIMEOUT"
        wall = time.perf_counter() - t0
        try:
            rss = float(Path(tf.name).read_text().strip().splitlines()[-1]) / 1024.0
        except (ValueError, IndexError):
            rss = float("nan")
    return {"status": code, "wall_s": round(wall, 2), "peak_rss_mb": round(rss, 1),
            "stderr_lines": len(err.splitlines()), "message": err.strip().splitlines()[0][:300] if err.strip() else ""}


def main(out: str | None = None) -> None:  # pragma: no cover - a measurement script
    import json
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, case in CASES:
            path = Path(tmp) / "case.toml"
            path.write_text(scenario_text(case), encoding="utf-8")
            row = {"case": label, **_measure(["certify", str(path)])}
            rows.append(row)
            print(f"{row['status']!s:>4} {row['wall_s']:6.2f}s {row['peak_rss_mb']:6.0f}MB {row['stderr_lines']} line(s)  {label:<28} {row['message'][:150]}",
                  flush=True)
    if out:
        Path(out).write_text(json.dumps(rows, indent=2), encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1] if len(sys.argv) > 1 else None)


__all__ = ["CASES", "CANARY_NAME", "paper_data", "dumps", "scenario_text", "canary_expression", "copy"]
