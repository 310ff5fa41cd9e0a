"""The [reference] section of scenario files: kinds, their keys, sample files, and the examples."""

from __future__ import annotations

import copy
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

from mpccert import ScenarioError, load_scenario
from mpccert.cli import main
from mpccert.scenario import bundled_text, parse_scenario, reference_note
from mpccert.trajectories import PolynomialReference

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
REST = [0, 0, 0, 0, 6.5625, -7.875, 3.28125, -0.46875]
ISSUE_POLY = {
    "kind": "polynomial",
    "durations": [2.0, 1.5],
    "coefficients": [[REST, [0], [-5]], [[3], [0], [-5]]],
    "yaw_coefficients": [[0], [0]],
}


def _short(reference: dict, duration: float = 2.0) -> dict:
    d = tomllib.loads(bundled_text("paper"))
    d["duration"] = duration
    d["reference"] = copy.deepcopy(reference)
    return d


def test_polynomial_kind_end_to_end_equals_the_library_object():
    s = parse_scenario(_short(ISSUE_POLY, duration=5.0))
    ref = s.reference()
    lib = PolynomialReference.from_segments(
        ISSUE_POLY["durations"], ISSUE_POLY["coefficients"], ISSUE_POLY["yaw_coefficients"], drag=(0.26, 0.28, 0.42)
    )
    t = np.linspace(0, 6, 61)
    assert np.array_equal(ref.position(t), lib.position(t))
    cert = s.certify()
    assert cert.holds and s.margin().exact
    note = reference_note(s)
    assert "holds the final point at rest after 3.5 s" in note and "polynomial, 2 segments of degree 7" in note
    assert s["reference.kind"] == "polynomial"
    # Scenario.values (unset keys as None) parses again, and to_dict / updated round trip
    import json

    vals = json.loads(json.dumps(s.values))
    assert np.array_equal(parse_scenario({**vals.pop(""), **vals}).reference().position(t), ref.position(t))
    s2 = s.updated({"outer_loop.gamma": 0.12})
    assert np.array_equal(s2.reference().position(t), ref.position(t))


def test_expressions_stay_the_default_kind(paper):
    assert paper["reference.kind"] == "expressions"
    assert reference_note(paper) is None


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda r: r.update(kind="spline"), r"reference\.kind must be one of 'expressions', 'polynomial'"),
        (lambda r: r.update(position=["t", "0", "0"]), r"reference\.position not used by reference\.kind = 'polynomial'"),
        (lambda r: r.update(waypoints=[[0, 0, 0], [1, 0, 0]]), r"reference\.waypoints not used by"),
        (lambda r: r.pop("coefficients"), r"missing required key reference\.coefficients for reference\.kind = 'polynomial'"),
        (lambda r: r.update(durations=[2.0, 0.0]), r"reference\.durations\[1\] = 0.0: every segment duration must be finite and > 0"),
        (lambda r: r.update(durations=[2.0]), r"coefficients must have one entry per segment \(1, as many as durations\); got 2"),
        (lambda r: r["coefficients"][1].__setitem__(0, [3.2]), r"not C3 .* at knot 1 \(t = 2 s, between segment 0 and segment 1\): the x position"),
        (lambda r: r.update(closed="yes"), r"reference\.closed must be true or false"),
        (lambda r: r.update(coefficients="x"), r"reference\.coefficients must be a list"),
        (lambda r: r.update(yaw="t", yaw_coefficients=[[0], [0]]), r"either as yaw_coefficients .* or as a yaw expression, not both"),
    ],
)
def test_polynomial_section_bad_input(change, match):
    r = copy.deepcopy(ISSUE_POLY)
    change(r)
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(_short(r))


def test_a_polynomial_that_does_not_end_at_rest_must_cover_the_run():
    r = {"kind": "polynomial", "durations": [2.0], "coefficients": [[[0, 0.5], [0], [-5]]]}
    with pytest.raises(ScenarioError, match=r"needs the reference until duration \+ outer_loop\.horizon \* outer_loop\.h = 3 s, "
                                          r"but the polynomial reference ends at 2 s .* Shorten duration to at most 1 s"):
        parse_scenario(_short(r))
    parse_scenario(_short(r, duration=1.0))


@pytest.mark.parametrize(
    "ref, match",
    [
        ({"kind": "waypoints", "waypoints": [[0, 0, -5], [1, 0]], "durations": [1.0]}, r"waypoints\[1\] must be a 3-vector"),
        ({"kind": "waypoints", "waypoints": [[0, 0, -5], [1, 0, -5]], "durations": [1.0, 2.0]}, r"durations must have 1 entries"),
        ({"kind": "waypoints", "waypoints": [[0, 0, -5], [1, 0, -5]]}, r"missing required key reference\.durations"),
        ({"kind": "waypoints", "waypoints": [[0, 0, -5], [1, 0, -5]], "durations": [1.0], "yaw_waypoints": [0.0]},
         r"yaw_waypoints must be 2 finite headings"),
    ],
)
def test_waypoint_section_bad_input(ref, match):
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(_short(ref))


def test_closed_course_repeats(tmp_path):
    r = {"kind": "waypoints", "waypoints": [[0, 0, -5], [2, 0, -5], [2, 2, -5], [0, 2, -5]], "durations": [1.5] * 4,
         "closed": True, "yaw_waypoints": [0.0, 0.5, 1.0, 0.5]}
    s = parse_scenario(_short(r, duration=10.0))
    ref = s.reference()
    assert ref.periodic and "repeats the closed course" in reference_note(s)
    assert np.allclose(ref.position([0.3, 6.3]), ref.position([6.3, 12.3]), atol=1e-9)


def _write_log(path: Path, t: np.ndarray, extra: str = "") -> None:
    rows = [f"{ti:.6f},{np.cos(ti):.9f},{np.sin(ti):.9f},-5" for ti in t]
    path.write_text("t,x,y,z\n" + "\n".join(rows) + "\n" + extra)


def test_samples_path_is_relative_to_the_scenario_file(tmp_path, monkeypatch):
    sub = tmp_path / "logs"
    sub.mkdir()
    _write_log(sub / "log.csv", np.arange(0, 4.0001, 0.02))
    toml = bundled_text("paper").replace("duration = 25.0", "duration = 2.0")
    a = toml.index("[reference]")
    b = toml.index("[outer_loop]")
    toml = toml[:a] + '[reference]\nkind = "samples"\nfile = "log.csv"\n\n' + toml[b:]
    (sub / "s.toml").write_text(toml)
    monkeypatch.chdir(tmp_path)            # not the scenario's directory
    s = load_scenario(sub / "s.toml")
    assert Path(s["reference.file"]) == (sub / "log.csv").resolve()
    assert s.reference().kind == "samples" and s.reference().fit.samples == 201
    assert "201 samples" in reference_note(s) and "TOO SPARSE" not in reference_note(s)
    _write_log(sub / "log.csv", np.arange(0, 4.0001, 0.5))       # 9 samples: too few
    sparse_toml = toml.replace("duration = 2.0", "duration = 1.0")
    (sub / "sparse.toml").write_text(sparse_toml)
    with pytest.raises(ScenarioError, match="too few"):
        load_scenario(sub / "sparse.toml")
    t = np.arange(0, 4.0001, 0.25)                                 # 17 samples of a 1 rad/s circle
    (sub / "log.csv").write_text("t,x,y,z\n" + "\n".join(f"{ti},{3*np.cos(2*ti)},{3*np.sin(2*ti)},-5" for ti in t) + "\n")
    assert "THE SAMPLES ARE TOO SPARSE" in reference_note(load_scenario(sub / "sparse.toml"))
    _write_log(sub / "log.csv", np.arange(0, 4.0001, 0.02))
    # the stored path is absolute: a modified copy still finds the file
    assert s.updated({"outer_loop.gamma": 0.12}).reference().fit.samples == 201
    (sub / "s2.toml").write_text(toml.replace('"log.csv"', '"missing.csv"'))
    with pytest.raises(ScenarioError, match=r"reference\.file: the sample file .*missing\.csv' does not exist"):
        load_scenario(sub / "s2.toml")
    (sub / "s3.toml").write_text(toml.replace('"log.csv"', '"."'))
    with pytest.raises(ScenarioError, match=r"is not a regular file"):
        load_scenario(sub / "s3.toml")
    (sub / "s4.toml").write_text(toml.replace("duration = 2.0", "duration = 3.5"))
    with pytest.raises(ScenarioError, match=r"the samples reference ends at 4 s .* log a longer flight"):
        load_scenario(sub / "s4.toml")
    _write_log(sub / "log.csv", np.arange(0, 4.0001, 0.02), extra="4.02,nan,0,-5\n")
    with pytest.raises(ScenarioError, match=r"log\.csv, line 203: NaN or infinite value"):
        load_scenario(sub / "s.toml")
    _write_log(sub / "log.csv", np.arange(0, 0.2, 0.02))
    with pytest.raises(ScenarioError, match=r"10 samples are too few for a spline of degree 5"):
        load_scenario(sub / "s.toml")


# ------------------------------------------------------------------ the examples
def test_racetrack_example_certifies_and_says_where_rho_is_smallest(capsys):
    code = main(["certify", str(EXAMPLES / "racetrack.toml")])
    out = capsys.readouterr().out
    assert code == 0 and "All checks hold." in out
    assert "reference: waypoints, 6 segments of degree 7" in out and "holds the final point at rest after 9.54 s" in out
    s = load_scenario(EXAMPLES / "racetrack.toml")
    m = s.margin()
    j = int(np.argmin(m.rho_k))
    # smallest rho on the upper thrust branch, in segment 4 (gate 5 to gate 6)
    assert m.T_max - s.reference().thrust([m.argmin_times[j]])[0] == pytest.approx(m.rho_k[j])
    assert 6.66 < m.argmin_times[j] < 8.1


def test_racetrack_report_section(tmp_path):
    from mpccert.report import _reference_blocks

    s = load_scenario(EXAMPLES / "racetrack.toml")
    figures: list = []
    blocks = _reference_blocks(s, s.margin(), tmp_path, figures)
    assert figures == [tmp_path / "reference_3d.png"] and figures[0].stat().st_size > 10_000
    text = "\n".join(getattr(b, "text", "") for b in blocks)
    assert "ρ is smallest" in text and "in segment 4 (6.66 to 8.1 s)" in text and "close to T_max" in text
    assert "holds the final point at rest after 9.54 s" in text and "exact interval minima" in text


def test_flight_log_example_matches_its_known_trajectory(tmp_path):
    gen = runpy.run_path(str(EXAMPLES / "make_flight_log.py"))
    out = gen["main"](tmp_path / "log.csv")
    assert out.read_bytes() == (EXAMPLES / "flight_log.csv").read_bytes()   # the shipped log is regenerable
    s = load_scenario(EXAMPLES / "flight_log.toml")
    assert s.reference().fit.samples == 601 and not s.reference().fit.sparse
    d = tomllib.loads((EXAMPLES / "flight_log.toml").read_text())
    d["reference"] = {"position": gen["POSITION"], "yaw": gen["YAW"]}
    exact = parse_scenario(d)
    t = np.linspace(0, 11, 1101)
    assert np.max(np.abs(s.reference().thrust(t) - exact.reference().thrust(t))) < 1e-3
    c, ce = s.certify(), exact.certify()
    assert c.holds and ce.holds
    assert c.rho_star == pytest.approx(ce.rho_star, rel=1e-3)


def test_rigorous_certificate_proves_polynomial_kinds():
    s = parse_scenario(_short(ISSUE_POLY, duration=1.0))
    cert = s.certify(rigorous=True)
    assert cert.rigorous and cert.holds == s.certify().holds
    m = s.margin()
    enc = m.enclosure()
    assert enc.all_converged
    # the float exact minima lie in the proved enclosure (up to float round-off of the evaluation)
    assert np.all(enc.lower <= m.rho_k + 1e-9) and np.all(m.rho_k <= enc.upper + 1e-9)
    assert np.max(enc.upper - enc.lower) < 1e-8
    ti = m.to_time_invariant()
    assert ti.exact and float(ti.enclosure().lower[0]) == enc.min_lower


def test_enclosure_of_pieces_brackets_dense_samples_and_catches_a_dip():
    """A dip between samples of a polynomial is in the proved bounds; the lower bound is below every sample."""
    from mpccert.margin import ThrustMargin

    # a short vertical hop: the thrust swings around g between samples
    ref = PolynomialReference.from_waypoints([[0, 0, -5], [0, 0, -5.15], [0, 0, -5]], [0.4, 0.4], drag=(0.26, 0.28, 0.42))
    m = ThrustMargin(ref, 30.0, 1.0, 0.05, duration=1.0, horizon=2)
    enc = m.enclosure()
    t = np.linspace(0.0, 1.1, 22001)
    rho = m.rho(t)
    j = np.minimum((t / 0.05).astype(int), m.rho_k.size - 1)
    for k in range(m.rho_k.size):
        assert enc.lower[k] <= rho[j == k].min() + 1e-12
    assert np.all(enc.lower <= m.rho_k + 1e-9) and np.all(m.rho_k <= enc.upper + 1e-9)


@pytest.mark.parametrize(
    "edit, fragment",
    [
        (lambda t: t.replace('file = "flight_log.csv"', 'file = "no-such-log.csv"'), "reference.file: the sample file"),
        (lambda t: t.replace("duration = 10.0", "duration = 12.0"), "the samples reference ends at 12 s"),
        (lambda t: t.replace("degree = 5", "degree = 4"), "reference.degree: degree must be an integer from 5 to 9"),
    ],
)
def test_cli_bad_reference_exits_2_with_one_line(capsys, tmp_path, edit, fragment):
    f = tmp_path / "log.toml"
    f.write_text(edit((EXAMPLES / "flight_log.toml").read_text()))
    (tmp_path / "flight_log.csv").write_bytes((EXAMPLES / "flight_log.csv").read_bytes())
    code = main(["certify", str(f)])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == ""
    assert fragment in captured.err and len(captured.err.strip().splitlines()) == 1
