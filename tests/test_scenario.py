"""Scenario files: validation, defaults, and the bundled paper scenario."""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import pytest

from mpccert import ScenarioError, load_scenario, paper_scenario
from mpccert.errors import InfeasibleReferenceError, InvalidParameterError, MpcCertError
from mpccert.layout import per_axis_to_block
from mpccert.scenario import SCHEMA, bundled_text, parse_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


def _paper_dict():
    return tomllib.loads(bundled_text("paper"))


def test_examples_paper_toml_is_the_bundled_scenario():
    assert (ROOT / "examples" / "paper.toml").read_text(encoding="utf-8") == bundled_text("paper")


def test_file_and_bundled_give_same_certificate(paper_certificate):
    c = load_scenario(ROOT / "examples" / "paper.toml").certify()
    np.testing.assert_array_equal(c.M_c, paper_certificate.M_c)
    assert c.rho_star == paper_certificate.rho_star
    assert [k.holds for k in c.checks] == [k.holds for k in paper_certificate.checks]


def test_paper_values_as_printed(paper):
    assert paper["outer_loop.h"] == 0.05 and paper["outer_loop.gamma"] == 0.1
    assert paper["outer_loop.horizon"] == 20
    assert paper["vehicle.T_max"] == 45.21
    assert paper["vehicle.drag"] == (0.26, 0.28, 0.42)
    assert paper["duration"] == 25.0


def test_paper_Q_is_read_per_axis(paper_certificate):
    # Decision (docs/paper-notes.md): the printed Q is per-axis [p v a eta] x, y, z.
    Q = paper_certificate.Q
    np.testing.assert_array_equal(np.diag(Q)[:3], [100, 100, 80])
    np.testing.assert_array_equal(np.diag(Q)[3:], np.ones(9))
    np.testing.assert_array_equal(Q, per_axis_to_block(np.diag([100, 1, 1, 1, 100, 1, 1, 1, 80, 1, 1, 1])))


def test_defaults_filled(paper):
    d = _paper_dict()
    del d["certificate"]
    s = parse_scenario(d)
    assert s["certificate.mc_method"] == SCHEMA["certificate"]["mc_method"].default
    assert s["certificate.kappa_fraction"] == 0.5


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d["outer_loop"].update(hh=0.1), r"unknown key\(s\) outer_loop.hh"),
        (lambda d: d.update(durration=3.0), r"unknown key\(s\) durration"),
        (lambda d: d.update(solver={"x": 1}), r"unknown section\(s\) \[solver\]"),
        (lambda d: d["outer_loop"].pop("Q_layout"), "missing required key outer_loop.Q_layout"),
        (lambda d: d.pop("duration"), "missing required key duration"),
        (lambda d: d["outer_loop"].update(h="0.05"), "outer_loop.h must be a number"),
        (lambda d: d["outer_loop"].update(horizon=20.5), "outer_loop.horizon must be an integer"),
        (lambda d: d["vehicle"].update(drag=[0.1, 0.2]), "vehicle.drag must be a list of 3 numbers"),
        (lambda d: d["reference"].update(position=["t", "t"]), "reference.position must be a list of 3 strings"),
        (lambda d: d["outer_loop"].update(Q=[1] * 11), "outer_loop.Q must be a list of 12 numbers"),
        (lambda d: d["outer_loop"].update(Q_layout="axis"), "Q_layout must be 'block' or 'per-axis'"),
        (lambda d: d["outer_loop"].update(h=True), "outer_loop.h must be a number"),
        (lambda d: d.update(vehicle=3), r"\[vehicle\] must be a table"),
    ],
)
def test_validation_errors_name_the_key(edit, match):
    d = copy.deepcopy(_paper_dict())
    edit(d)
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(d)


def test_scenario_error_is_value_error():
    with pytest.raises(ValueError):
        parse_scenario({"name": "x"})


@pytest.mark.parametrize(
    "edit, error, match",
    [
        (lambda d: d["outer_loop"].update(h=-0.05), ScenarioError, r"outer_loop\.h must be > 0.*got -0\.05"),
        (lambda d: d["outer_loop"].update(gamma=0.0), ScenarioError, r"outer_loop\.gamma must be > 0"),
        (lambda d: d["vehicle"].update(drag=[0.26, -0.28, 0.42]), ScenarioError, r"vehicle\.drag\[1\] must be > 0"),
        (lambda d: d["vehicle"].update(T_max=9.0), ScenarioError, r"vehicle\.T_max must exceed vehicle\.g"),
        (lambda d: d["outer_loop"].update(delta=-1.0), ScenarioError, r"outer_loop\.delta must be >= 0"),
        (lambda d: d["reference"].update(position=["2*cos(4*t)", "2*sin(4*t)", "-10 + 2*sin(2*t"]), MpcCertError,
         r"reference\.position\[2\]: cannot parse"),
        (lambda d: d["reference"].update(yaw="0.2*s"), MpcCertError, r"reference\.yaw: unknown symbol at column 5: 's'"),
        (lambda d: d["outer_loop"].update(polytope="sphere"), InvalidParameterError, r"outer_loop\.polytope: polytope must be one of"),
        (lambda d: d.update(duration=25.01), ScenarioError, r"duration must be a positive whole number of samples"),
    ],
)
def test_bad_values_are_rejected_at_load(edit, error, match):
    # every input is validated when the scenario is read, before any work
    d = copy.deepcopy(_paper_dict())
    edit(d)
    with pytest.raises(error, match=match) as info:
        parse_scenario(d, source="test.toml")
    assert str(info.value).startswith("test.toml: ")


def test_infeasible_reference_is_a_typed_error_at_certify():
    # the thrust band is checked where rho is computed (it needs the minimisation of rho)
    d = copy.deepcopy(_paper_dict())
    d["vehicle"]["T_max"] = 36.0
    s = parse_scenario(d, source="test.toml")
    with pytest.raises(InfeasibleReferenceError, match="first at t =") as info:
        s.certify()
    assert "test.toml" in str(info.value)


def test_load_scenario_errors(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)


def test_unknown_bundled_name():
    with pytest.raises(ScenarioError, match="available: paper"):
        paper_scenario("nope")


def test_certify_override_validation(paper):
    with pytest.raises(ScenarioError, match="unknown certificate override"):
        paper.certify(kappa=0.3)


def test_scenario_builds_each_object_once(paper):
    assert paper.model() is paper.model()
    assert paper.margin() is paper.margin()


def test_updated_revalidates_and_round_trips(paper):
    same = parse_scenario(paper.to_dict())
    assert same.values == paper.values
    s = paper.updated({"outer_loop.gamma": 0.5, "duration": 10.0})
    assert s["outer_loop.gamma"] == 0.5 and s["duration"] == 10.0
    assert paper["outer_loop.gamma"] == 0.1  # the original is untouched
    with pytest.raises(ScenarioError, match="unknown scenario key 'outer_loop.gama'"):
        paper.updated({"outer_loop.gama": 0.5})
    with pytest.raises(ScenarioError, match="outer_loop.h must be a number"):
        paper.updated({"outer_loop.h": "fast"})


# ------------------------------------------------------------------ caps and numbers that do not fit a float (issue 10)
@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d.update(duration=1e300), r"sampling intervals .* above the cap of 100000"),
        (lambda d: d.update(duration=1e6), r"sampling intervals .* above the cap"),
        (lambda d: d["outer_loop"].update(h=1e-300), r"outer_loop\.h / outer_loop\.gamma = .* outside"),
        (lambda d: d["outer_loop"].update(h=25.0), r"outer_loop\.h / outer_loop\.gamma = 250"),
        (lambda d: d["outer_loop"].update(gamma=1e-300), r"outer_loop\.h / outer_loop\.gamma"),
        (lambda d: d["outer_loop"].update(horizon=10**30), r"outer_loop\.horizon must be an integer between 1 and 50"),
        (lambda d: d["outer_loop"].update(horizon=2**63 - 1), r"outer_loop\.horizon .*the cap"),
        (lambda d: d["outer_loop"]["Q"].__setitem__(0, int("9" * 400)), r"outer_loop\.Q\[0\]: the integer .* does not fit a float"),
        (lambda d: d["vehicle"].update(T_max=int("9" * 400)), r"vehicle\.T_max: the integer 999.*\.\.\. does not fit"),
        (lambda d: d["vehicle"].update(T_max=float("inf")), r"vehicle\.T_max must be a finite number; got inf"),
        (lambda d: d["outer_loop"].update(delta=float("nan")), r"outer_loop\.delta must be a finite number; got nan"),
        (lambda d: d["certificate"].update(kappa_fraction=1e-300), r"certificate\.kappa_fraction must lie in \[1e-06, 1\)"),
        (lambda d: d["certificate"].update(lu_factor=1.0), r"certificate\.lu_factor must be > 1"),
        (lambda d: d["certificate"].update(theta_factor=0.5), r"certificate\.theta_factor must be >= 1"),
        (lambda d: d["certificate"].update(mc_method="magic"), r"certificate\.mc_method must be 'lyapunov' or 'sdp'"),
        (lambda d: d["simulation"].update(substeps=10**9), r"simulation\.substeps must be an integer between 1 and 1000"),
        (lambda d: (d.update(duration=150.0), d["simulation"].update(substeps=1000)), r"3000 \* 1000 = 3000000 RK4 steps is above the cap"),
        (lambda d: d["vehicle"].update(J=[1.0, -1.0, 1.0]), r"vehicle\.J must be positive definite"),
        (lambda d: d["vehicle"].update(drag=[2.6e-7, 0.28, 0.42]), r"vehicle\.drag\[0\] is too small for outer_loop\.h"),
        # absurd drag was reported as a singular heading (g lost in rounding against D v): now named
        (lambda d: d["vehicle"].update(drag=[4e299, 0.28, 0.42]), r"vehicle\.drag\[0\] must be at most 1e\+06 1/s"),
        (lambda d: d["vehicle"].update(drag=[0.26, 0.28, 1.000001e6]), r"vehicle\.drag\[2\] must be at most"),
        (lambda d: d["outer_loop"].update(R=[1.0, 1.0, 1e-14]), r"outer_loop\.R has condition number"),
        (lambda d: d["inner_loop"].update(K_R_factor=0.0), r"inner_loop\.K_R_factor must be > 0"),
        (lambda d: d["inner_loop"].update(k=[1.0, -5.0, 1.0]), r"inner_loop\.k\[1\] must be > 0"),
        (lambda d: d["outer_loop"].update(polytope="geodesic-100"), r"outer_loop\.polytope: .* above the cap of 720 facets"),
        (lambda d: d["reference"].update(yaw="sqrt(t)"), r"reference\.yaw: the yaw rate is not finite at t = 0\.0"),
        (lambda d: d["reference"].update(yaw="0.2*t + I"), r"reference\.yaw: unknown symbol at column 9: 'I'"),
        (lambda d: d["reference"]["position"].__setitem__(0, "2*cos(4*t) + sqrt(-1)"), r"reference\.position\[0\]: the value is complex"),
        (lambda d: d["reference"]["position"].__setitem__(2, "-10 + log(t)"), r"reference\.position: the position is not finite at t = 0\.0"),
        (lambda d: d["reference"]["position"].__setitem__(0, "t+" * 50000 + "t"), r"reference\.position\[0\] is 100001 characters long"),
    ],
)
def test_caps_and_ranges_name_the_key(edit, match):
    d = copy.deepcopy(_paper_dict())
    edit(d)
    with pytest.raises(MpcCertError, match=match) as info:
        parse_scenario(d, source="s.toml")
    assert str(info.value).startswith("s.toml: ")
    assert len(str(info.value)) < 700


def test_drag_at_its_cap_is_accepted():
    """vehicle.drag = 1e6 1/s is the largest accepted; the check is d <= MAX_DRAG, not d < MAX_DRAG."""
    from mpccert._scenario_schema import MAX_DRAG

    d = copy.deepcopy(_paper_dict())
    d["vehicle"]["drag"] = [MAX_DRAG, 0.28, 0.42]
    assert parse_scenario(d, source="s.toml")["vehicle.drag"][0] == MAX_DRAG == 1e6


def test_the_paper_is_far_inside_the_caps():
    from mpccert import scenario as S

    assert (25.0 + 20 * 0.05) / 0.05 < S.MAX_INTERVALS / 3
    assert 20 < S.MAX_HORIZON and 25 < S.MAX_SUBSTEPS


# ------------------------------------------------------------------ the typed facade
def test_facade_methods_return_library_objects(paper):
    from mpccert.cascade import AttitudeGains, InitialCondition
    from mpccert.certificate import Certificate

    assert isinstance(paper.attitude_gains(), AttitudeGains) and paper.attitude_gains() is paper.attitude_gains()
    ic = paper.initial_condition()
    assert isinstance(ic, InitialCondition) and ic is paper.initial_condition()
    np.testing.assert_array_equal(ic.body.p, paper["simulation.initial_position"])
    np.testing.assert_array_equal(ic.a_d, 0.0)
    np.testing.assert_allclose(np.diag(paper.attitude_gains().K_omega), 30.0 * np.diag(paper.vehicle().J))
    c = paper.controller_certificate("baseline")
    assert isinstance(c, Certificate) and c is paper.controller_certificate("baseline")
    assert np.ptp(c.rho_k) == 0.0 and c.polytope.name == "cube"  # the constant radius min rho(t)
    assert (paper.h, paper.duration, paper.rk4_substeps()) == (0.05, 25.0, 25)


def test_controller_certificate_rejects_bad_input(paper):
    from mpccert.scenario import controller_certificate

    with pytest.raises(InvalidParameterError, match="controller must be one of"):
        paper.controller_certificate("e-mpc")
    with pytest.raises(ScenarioError, match="unknown certificate override"):
        paper.controller_certificate("c-mpc", kappa=0.3)
    with pytest.raises(InvalidParameterError, match="scenario must be a Scenario"):
        controller_certificate(paper.values, "c-mpc")
    assert controller_certificate(paper, "d-mpc") is paper.controller_certificate("d-mpc")
    assert paper.controller_certificate("d-mpc", kappa_fraction=0.4).kappa != paper.controller_certificate("d-mpc").kappa


def test_certify_on_is_certify_with_another_set(paper, paper_certificate):
    """certify_on(U) keeps the scenario's design and settings; only U changes."""
    from mpccert.polytope import cube, dodecahedron

    same = paper.certify_on(dodecahedron())   # the paper scenario's own set: certify's numbers
    np.testing.assert_array_equal(same.M_c, paper_certificate.M_c)
    np.testing.assert_array_equal(same.rho_k, paper_certificate.rho_k)
    assert same.u_max == paper_certificate.u_max and same is not paper_certificate
    on_cube = paper.certify_on(cube())        # the D-MPC's certificate
    d_mpc = paper.controller_certificate("d-mpc")
    assert on_cube.polytope.name == "cube" and on_cube.u_max == d_mpc.u_max
    np.testing.assert_array_equal(on_cube.rho_k, d_mpc.rho_k)
    assert paper.certify_on(cube(), kappa_fraction=0.25).kappa == pytest.approx(0.5 * d_mpc.kappa)
    with pytest.raises(ScenarioError, match="unknown certificate override"):
        paper.certify_on(cube(), kapa_fraction=0.25)
    with pytest.raises(InvalidParameterError, match="polytope must be a Polytope"):
        paper.certify_on("cube")


def test_simulate_starts_from_the_scenarios_initial_condition(paper):
    """Scenario.simulate is simulate_outer_loop on the controller's certificate, from [simulation]'s start."""
    from mpccert.mpc import TrackingMPC
    from mpccert.simulate import initial_error_at_rest, simulate_outer_loop

    r = paper.simulate("d-mpc", steps=3)
    ref = paper.reference()
    np.testing.assert_array_equal(r.x[0], initial_error_at_rest(ref))  # the defaults: at rest at the origin
    direct = simulate_outer_loop(TrackingMPC(paper.controller_certificate("d-mpc")), ref, paper.margin(),
                                 initial_error_at_rest(ref), steps=3, controller="d-mpc")
    np.testing.assert_array_equal(r.x, direct.x)
    assert r.controller == "d-mpc" and r.path and all(p is not None for p in r.path)
    moved = paper.updated({"simulation.initial_position": [1.0, -2.0, 0.5], "simulation.initial_velocity": [0.0, 0.5, 0.0]})
    m = moved.simulate("d-mpc", steps=2)
    expected = initial_error_at_rest(ref, [1.0, -2.0, 0.5])
    expected[3:6] -= [0.0, 0.5, 0.0]
    np.testing.assert_allclose(m.x[0], expected, rtol=0, atol=1e-15)
    x0 = np.zeros(12)
    np.testing.assert_array_equal(paper.simulate("c-mpc", steps=1, x0=x0).x[0], x0)


def test_cascade_method_is_run_cascade_on_the_scenarios_objects(paper):
    from mpccert.cascade import simulate_cascade

    a = paper.cascade("d-mpc", duration=0.1)
    b = simulate_cascade(paper, controller="d-mpc", duration=0.1)
    np.testing.assert_array_equal(a.p, b.p)
    np.testing.assert_array_equal(a.outer.u, b.outer.u)
    with pytest.raises(InvalidParameterError, match="whole number of samples"):
        paper.cascade("d-mpc", duration=0.07)
    with pytest.raises(InvalidParameterError, match="exceeds the scenario's duration"):
        paper.steps_of(30.0)
    with pytest.raises(InvalidParameterError, match="controller must be one of"):
        paper.cascade("x-mpc")
    assert paper.steps_of(1.0) == 20


def test_only_the_scenario_reads_its_table_and_imports_are_at_the_top():
    """No module but the scenario's own reads its table; the scenario modules and mpc.py import at the top only."""
    import ast

    import mpccert

    root = Path(mpccert.__file__).parent
    import re

    readers = re.compile(r"\.values\[|scenario\.values|\.values\.items\(\)")
    own = {"scenario.py", "_scenario_schema.py", "_scenario_reference.py"}
    for path in sorted(root.glob("*.py")):
        if path.name not in own:
            assert not readers.search(path.read_text(encoding="utf-8")), path.name
    assert readers.search((root / "scenario.py").read_text(encoding="utf-8"))  # the pattern can match
    for name in ("scenario.py", "_scenario_schema.py", "_scenario_reference.py", "mpc.py", "_mpc_backends.py",
                 "outcomes.py"):
        tree = ast.parse((root / name).read_text(encoding="utf-8"))
        local = [
            (node.name, sub.lineno)
            for node in ast.walk(tree) if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            for sub in ast.walk(node) if isinstance(sub, (ast.Import, ast.ImportFrom))
        ]
        # clarabel/cvxpy/daqp are optional at import time of the MPC (only built on use): allowed there
        local = [(f, n) for f, n in local
                 if name not in ("mpc.py", "_mpc_backends.py") or f not in ("__init__", "_clarabel_settings", "_retry")]
        assert not local, f"{name}: imports inside functions at {local}"
