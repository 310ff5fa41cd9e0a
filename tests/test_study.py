"""Tests of mpccert.study and ``mpccert polytopes``: the trade-off table, u_max, plots, the CLI.

Table entries are recomputed from their definitions (rows, Qhull volumes,
1/max||f||), and u_max against Lemma 4 and against a full certificate.
"""

from __future__ import annotations

import dataclasses
import json
import math

import matplotlib
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from mpccert import certify
from mpccert.cli import main
from mpccert.constraints import rho_star
from mpccert.errors import InvalidParameterError
from mpccert.polytope import cube, dodecahedron, icosahedron, octahedron, sphere_polytope
from mpccert.study import (
    DEFAULT_FIBONACCI_SIZES,
    DEFAULT_GEODESIC_FREQUENCIES,
    TradeoffRow,
    default_polytopes,
    plot_polytope,
    plot_tradeoff,
    polytope_tradeoff,
    scenario_rho_star,
)

SQRT3 = math.sqrt(3.0)
KEYS = {"name", "facets", "rows", "inradius", "volume_fraction", "cube_halfwidth"}
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def table():
    return polytope_tradeoff()


@pytest.fixture(scope="module")
def paper_rho_star(paper):
    return rho_star(paper.margin().rho_k, paper.model().h_over_gamma).rho_star


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


# -------------------------------------------------------------------- table
def test_default_table_lists_every_generator_in_order(table):
    names = [r.name for r in table]
    expected = (
        ["cube", "octahedron", "dodecahedron", "icosahedron"]
        + [f"sphere-fibonacci-{n}" for n in DEFAULT_FIBONACCI_SIZES]
        + [f"geodesic-{f}" for f in DEFAULT_GEODESIC_FREQUENCIES]
    )
    assert names == expected
    assert all(isinstance(r, TradeoffRow) and r.u_max is None for r in table)


def test_table_entries_follow_their_definitions(table):
    for r, P in zip(table, default_polytopes()):
        assert r.name == P.name
        assert r.rows == P.rows.shape[0] and r.facets == 2 * r.rows
        assert r.inradius == pytest.approx(1.0 / np.max(np.linalg.norm(P.rows, axis=1)), rel=1e-14)
        assert r.cube_halfwidth == pytest.approx(1.0 / np.max(np.sum(np.abs(P.rows), axis=1)), rel=1e-14)
        V = P.vertices
        vol = ConvexHull(V).volume / (4.0 * math.pi / 3.0 * np.max(np.linalg.norm(V, axis=1)) ** 3)
        assert r.volume_fraction == pytest.approx(vol, rel=1e-12)
        # the claims the documentation makes
        assert 0.0 < r.inradius < 1.0 and 0.0 < r.volume_fraction < 1.0
        assert r.cube_halfwidth <= 1.0 / SQRT3 * (1.0 + 1e-12)
    by_name = {r.name: r for r in table}
    assert by_name["dodecahedron"].rows == 6 and by_name["cube"].rows == 3
    fib = [by_name[f"sphere-fibonacci-{n}"].volume_fraction for n in DEFAULT_FIBONACCI_SIZES]
    assert np.all(np.diff(fib) > 0)


def test_rows_are_frozen_and_serialise_with_the_documented_keys(table):
    r = table[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.rows = 1  # type: ignore[misc]
    assert set(r.to_dict()) == KEYS
    assert set(dataclasses.replace(r, u_max=1.0).to_dict()) == KEYS | {"u_max"}


def test_u_max_is_rho_star_times_cube_halfwidth(paper, paper_rho_star):
    rows = polytope_tradeoff(scenario=paper)
    assert scenario_rho_star(paper).rho_star == pytest.approx(paper_rho_star, rel=1e-15)
    for r in rows:
        assert r.u_max == pytest.approx(paper_rho_star * r.cube_halfwidth, rel=1e-14)
    by_name = {r.name: r for r in rows}
    for name in ("cube", "dodecahedron"):  # Theorem 3: u_max = rho*/sqrt3
        assert by_name[name].u_max == pytest.approx(paper_rho_star / SQRT3, rel=1e-14)
    # no polytope in the unit ball does better than rho*/sqrt3
    assert max(r.u_max for r in rows) <= paper_rho_star / SQRT3 * (1.0 + 1e-12)


def test_u_max_agrees_with_a_full_certificate_for_the_icosahedron(paper):
    o = paper.values["outer_loop"]
    cert = certify(
        paper.model(), paper.margin(), icosahedron(), o["Q"], o["R"], o["horizon"], Q_layout=o["Q_layout"]
    )
    (row,) = polytope_tradeoff([icosahedron()], scenario=paper)
    assert cert.polytope.name == "icosahedron"
    assert cert.cube_halfwidth == pytest.approx(row.cube_halfwidth, rel=1e-15)
    assert cert.u_max == pytest.approx(row.u_max, rel=1e-13)
    assert cert.rho_star == pytest.approx(scenario_rho_star(paper).rho_star, rel=1e-15)
    assert cert.holds, [c.key for c in cert.failed]
    assert all(c.holds for c in cert.verify())


def test_tradeoff_arguments():
    rows = polytope_tradeoff(["octahedron", sphere_polytope(20)], rho_star=2.0)
    assert [r.name for r in rows] == ["octahedron", "sphere-fibonacci-20"]
    assert rows[0].u_max == pytest.approx(2.0 / 3.0, rel=1e-14)
    with pytest.raises(InvalidParameterError, match="not both"):
        polytope_tradeoff(["cube"], scenario=object(), rho_star=1.0)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="polytopes"):
        polytope_tradeoff([np.eye(3)])  # type: ignore[list-item]
    with pytest.raises(InvalidParameterError, match="tetrahedron"):
        polytope_tradeoff(["tetrahedron"])


def test_orient_improves_only_the_cube():
    plain, turned = (polytope_tradeoff([octahedron(), cube()], orient=o) for o in (False, True))
    assert turned[0].name == "octahedron-best-cube"
    assert turned[0].cube_halfwidth >= (math.sqrt(2.0) - 1.0) * (1.0 - 1e-9) > plain[0].cube_halfwidth
    for a, b in zip(plain, turned):
        assert (a.facets, a.rows) == (b.facets, b.rows)
        assert b.inradius == pytest.approx(a.inradius, rel=1e-12)
        assert b.volume_fraction == pytest.approx(a.volume_fraction, rel=1e-10)
    assert turned[1].cube_halfwidth == pytest.approx(1.0 / SQRT3, rel=1e-12)


# -------------------------------------------------------------------- plots
def test_plot_functions_write_pngs_without_touching_the_backend(tmp_path, table):
    backend = matplotlib.get_backend()
    a = plot_polytope(dodecahedron(), tmp_path / "d.png")
    b = plot_tradeoff(table, tmp_path / "t.png")
    for f in (a, b):
        assert f.read_bytes()[:8] == PNG
    assert matplotlib.get_backend() == backend
    with pytest.raises(InvalidParameterError, match="empty"):
        plot_tradeoff([], tmp_path / "none.png")


# ---------------------------------------------------------------------- CLI
def test_cli_json_keys_without_and_with_scenario(capsys, paper_rho_star):
    code, out, err = run(capsys, "polytopes", "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert isinstance(data, list) and len(data) == len(default_polytopes())
    assert all(set(d) == KEYS for d in data)
    code, out, _ = run(capsys, "polytopes", "--scenario", "paper", "--json")
    assert code == 0
    data = json.loads(out)
    assert all(set(d) == KEYS | {"u_max"} for d in data)
    dod = next(d for d in data if d["name"] == "dodecahedron")
    assert dod["u_max"] == pytest.approx(paper_rho_star / SQRT3, rel=1e-14)
    assert dod["rows"] == 6 and dod["facets"] == 12


def test_cli_table_text(capsys):
    code, out, err = run(capsys, "polytopes", "--scenario", "paper")
    assert code == 0 and err == ""
    for word in ["name", "facets", "rows", "inradius", "vol. frac.", "cube half-w.", "u_max", "ρ*",
                 "dodecahedron", "geodesic-4", "sphere-fibonacci-362"]:
        assert word in out
    code, out, _ = run(capsys, "polytopes")
    assert code == 0 and "u_max" not in out and "icosahedron" in out


def test_cli_plot_writes_the_files(capsys, tmp_path):
    d = tmp_path / "plots"
    code, out, err = run(capsys, "polytopes", "--plot", str(d))
    assert code == 0, err
    names = {"cube", "octahedron", "dodecahedron", "icosahedron", "sphere-fibonacci-42", "geodesic-2", "tradeoff"}
    assert {p.stem for p in d.glob("*.png")} == names
    assert all(p.read_bytes()[:8] == PNG for p in d.glob("*.png"))


def test_cli_bad_input_exits_2_with_one_line(capsys, tmp_path):
    code, out, err = run(capsys, "polytopes", str(tmp_path / "missing.toml"))
    assert code == 2 and out == "" and err.count("\n") == 1 and err.startswith("mpccert: error:")
    code, _, err = run(capsys, "polytopes", str(tmp_path / "missing.toml"), "--scenario", "paper")
    assert code == 2 and "not both" in err and err.count("\n") == 1
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run(capsys, "polytopes", "--plot", str(blocker / "sub"))
    assert code == 2 and "cannot write plots" in err and err.count("\n") == 1
