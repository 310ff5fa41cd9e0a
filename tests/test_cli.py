"""The command line: output, JSON keys, exit statuses, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from notation_helpers import assert_cites_printed_numbers

from mpccert.citations import EQUATION_NUMBERS
from mpccert.cli import main

ROOT = Path(__file__).resolve().parents[1]


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_certify_bundled_paper_text(capsys):
    code, out, err = run(capsys, "certify", "--scenario", "paper")
    assert code == 0, err
    for word in ["ρ*", "κ", "L_u", "λ", "Θ", "h/γ", "Checks", "All checks hold.", "m/s²", "s²/m"]:
        assert word in out
    assert err == ""
    assert_cites_printed_numbers(out)
    assert f"eq. ({EQUATION_NUMBERS['h/gam cons']}), Theorem 2" in out


def test_certify_json_keys(capsys):
    code, out, _ = run(capsys, "certify", "--scenario", "paper", "--json")
    assert code == 0
    d = json.loads(out)
    for key in ["A_d", "B_d", "M_c", "M_q", "K", "kappa", "kappa_sup", "L_u", "lambda", "theta",
                "rho_star", "u_max", "rho_min", "rho_tilde_plus_min", "rho_bar_plus_min", "hgamma", "checks"]:
        assert key in d, key
    assert set(d["hgamma"]) >= {"holds", "status", "worst_k", "min_ratio", "bound"}
    assert all(set(c) >= {"key", "name", "equation", "value", "bound", "holds", "status"} for c in d["checks"])
    assert d["rigorous"] is False and all(c["status"] == "holds" for c in d["checks"])


def test_file_equals_bundled(capsys):
    _, a, _ = run(capsys, "certify", "--scenario", "paper", "--json")
    _, b, _ = run(capsys, "certify", str(ROOT / "examples" / "paper.toml"), "--json")
    da, db = json.loads(a), json.loads(b)
    for d in (da, db):
        d.pop("timings")
    assert da == db


def test_sdp_method(capsys):
    code, out, _ = run(capsys, "certify", "--scenario", "paper", "--json", "--mc-method", "sdp")
    assert code == 0
    assert json.loads(out)["mc_method"] == "sdp"


def test_hgamma_failure_exits_1_and_names_worst_k(capsys, tmp_path):
    text = (ROOT / "examples" / "paper.toml").read_text().replace("gamma = 0.1 ", "gamma = 0.5 ")
    f = tmp_path / "slow_filter.toml"
    f.write_text(text)
    code, out, _ = run(capsys, "certify", str(f))
    assert code == 1
    assert "FAIL h/γ condition" in out
    assert "h/γ worst k" in out
    # the hint names the gamma that repairs it, and a sampling period from the scan
    hint = next(line for line in out.splitlines() if "repair: h/γ condition fails" in line)
    assert "decrease γ below" in hint and "examples/repair_hgamma.py" in hint
    assert_cites_printed_numbers(out)
    code, out, _ = run(capsys, "certify", str(f), "--json")
    assert code == 1
    d = json.loads(out)
    assert d["hgamma"]["holds"] is False and isinstance(d["hgamma"]["worst_k"], int)


def test_certify_rigorous_paper_exits_0_with_every_check_proved(capsys):
    code, out, err = run(capsys, "certify", "--scenario", "paper", "--rigorous")
    assert code == 0, out + err
    assert "rigorous (ball arithmetic)" in out and "All checks proved." in out
    assert "Proved enclosures" in out and "ρ* of the true ρ(j)" in out
    assert_cites_printed_numbers(out)
    code, out, _ = run(capsys, "certify", "--scenario", "paper", "--rigorous", "--json")
    assert code == 0
    d = json.loads(out)
    assert d["rigorous"] is True and d["hgamma"]["status"] == "proved"
    assert len(d["rho_k_lower"]) == len(d["rho_k_upper"]) == 520
    assert all(c["status"] == "proved" and len(c["enclosure"]) == 2 for c in d["checks"])


def test_certify_rigorous_refuted_exits_1_and_says_which_and_why(capsys, tmp_path):
    text = (ROOT / "examples" / "paper.toml").read_text().replace("gamma = 0.1 ", "gamma = 0.5 ")
    f = tmp_path / "slow_filter.toml"
    f.write_text(text)
    code, out, _ = run(capsys, "certify", str(f), "--rigorous")
    assert code == 1
    assert "NOT PROVED" in out
    assert "hgamma: refuted: enclosure [" in out and "refuted at k = 0" in out
    code, out, _ = run(capsys, "certify", str(f), "--rigorous", "--json")
    assert code == 1
    d = json.loads(out)
    assert d["hgamma"]["status"] == "refuted" and d["hgamma"]["refuted_k"]


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["certify"], "either a scenario file or --scenario"),
        (["certify", "x.toml", "--scenario", "paper"], "either a scenario file or --scenario"),
        (["certify", "does-not-exist.toml"], "cannot read scenario file"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, fragment):
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert fragment in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_argparse_errors_exit_2_one_line(capsys):
    # the real entry point once (python -m mpccert); the other argument errors in process (same parser)
    proc = subprocess.run([sys.executable, "-m", "mpccert", "frobnicate"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("mpccert: error:")
    assert "Traceback" not in proc.stderr
    for argv in (["certify", "--scenario", "nope"], []):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
        err = capsys.readouterr().err
        assert err.strip().startswith("mpccert: error:") and len(err.strip().splitlines()) == 1
        assert "Traceback" not in err


def test_bad_scenario_value_exits_2(capsys, tmp_path):
    text = (ROOT / "examples" / "paper.toml").read_text().replace("T_max = 45.21", "T_max = 36.0")
    f = tmp_path / "weak.toml"
    f.write_text(text)
    code, out, err = run(capsys, "certify", str(f))
    assert code == 2 and out == ""
    assert "infeasible" in err and "first at t =" in err
    assert len(err.strip().splitlines()) == 1


def test_unknown_key_exits_2(capsys, tmp_path):
    text = (ROOT / "examples" / "paper.toml").read_text().replace("h = 0.05", "hh = 0.05")
    f = tmp_path / "typo.toml"
    f.write_text(text)
    code, _, err = run(capsys, "certify", str(f))
    assert code == 2 and "outer_loop.hh" in err


def test_simulate_outer_loop_json(capsys):
    code, out, _ = run(capsys, "simulate", "--scenario", "paper", "--controller", "d-mpc", "--json")
    assert code == 0
    (d,) = json.loads(out)
    for key in ["controller", "rmse", "rmse_combined", "min_polytope_margin", "min_ball_margin", "min_thrust",
                "max_thrust", "max_cost_increase", "fallbacks", "inaccurate", "wall_s"]:
        assert key in d, key
    assert d["controller"] == "d-mpc" and len(d["rmse"]) == 3


def test_simulate_text_shows_margins_with_their_allowance_and_the_initial_error_in_words(capsys):
    code, out, _ = run(capsys, "simulate", "--scenario", "paper", "--controller", "d-mpc")
    assert code == 0
    assert "initial error: position error p̃(0) = p̄(0) − p(0) = (2, 0, −10) m" in out
    assert "velocity error ṽ(0) = v̄(0) − v(0) = (0, 8, 4) m/s" in out and "-0." not in out.splitlines()[1]
    row = next(line for line in out.splitlines() if line.startswith("d-mpc"))
    assert row.count("≥ -1e-06 ok") == 2, row      # both margins carry the allowance their check grants
    assert_cites_printed_numbers(out)


def test_json_keys_are_ascii_and_keep_the_labels(capsys):
    _, out, _ = run(capsys, "certify", "--scenario", "paper", "--json")
    d = json.loads(out)

    def keys(obj):
        if isinstance(obj, dict):
            for k, v in obj.items():
                yield k
                yield from keys(v)
        elif isinstance(obj, list):
            for v in obj:
                yield from keys(v)

    assert all(k.isascii() for k in keys(d))
    hg = next(c for c in d["checks"] if c["key"] == "hgamma")
    assert hg["equation_labels"] == ["h/gam cons"] and hg["equation"].startswith("eq. (38)")


def test_simulate_cascade_json_and_initial_error(capsys, tmp_path):
    # the paper scenario cut to its first 5 s (the full cascade is a slow test of test_cascade)
    text = (ROOT / "examples" / "paper.toml").read_text()
    assert "duration = 25.0" in text
    short = tmp_path / "paper_5s.toml"
    short.write_text(text.replace("duration = 25.0", "duration = 5.0"))
    code, out, _ = run(capsys, "simulate", str(short), "--cascade", "--controller", "baseline", "--json",
                       "--initial-error", "0.1,-0.1,0.1,0,0,0")
    assert code == 0
    (d,) = json.loads(out)
    assert "max_attitude_error_final" in d and d["controller"] == "baseline"
    assert d["rmse_combined"] < 0.5  # starts next to the reference (from rest at the origin: about 2.2)


def test_simulate_bad_initial_error_exits_2(capsys):
    code, _, err = run(capsys, "simulate", "--scenario", "paper", "--initial-error", "1,2,3")
    assert code == 2 and "6 numbers" in err


def test_audit_subcommand_json(capsys):
    code, out, _ = run(capsys, "audit", "--scenario", "paper", "--examples", "5", "--json")
    assert code == 0
    rows = json.loads(out)
    assert rows and all(set(r) == {"claim", "examples", "counterexamples", "worst_margin", "example"} for r in rows)
    assert all(r["counterexamples"] == 0 for r in rows)


# ------------------------------------------------------------------ exit statuses (issue 10)
def test_version(capsys):
    from mpccert import __version__

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"mpccert {__version__}"


def test_internal_error_is_status_3_with_one_line(capsys, monkeypatch):
    import mpccert.cli as cli

    def broken(args):
        print("partial table")
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli, "_cmd_certify", broken)
    parser_args = ["certify", "--scenario", "paper"]
    code, out, err = run(capsys, *parser_args)
    assert code == cli.EXIT_INTERNAL_ERROR == 3
    assert out == ""  # no partial output
    assert err.count("\n") == 1 and "internal error: ZeroDivisionError: a bug" in err
    assert err.rstrip().endswith("(rerun with --debug for the traceback)")
    code, out, err = run(capsys, "--debug", *parser_args)
    assert code == 3 and "Traceback" in err and "ZeroDivisionError" in err
    assert err.splitlines()[-1].startswith("mpccert: error: internal error")


def test_solver_error_is_status_3(capsys, monkeypatch):
    import mpccert.cli as cli
    from mpccert.errors import SolverError

    def failing(args):
        raise SolverError("the SDP solver reported 'infeasible_inaccurate'")

    monkeypatch.setattr(cli, "_cmd_certify", failing)
    code, out, err = run(capsys, "certify", "--scenario", "paper")
    assert code == 3 and out == ""
    assert err.startswith("mpccert: error: solver failure: the SDP solver") and err.count("\n") == 1


def test_bad_input_prints_no_warnings_and_no_output(capsys, monkeypatch):
    import warnings

    import numpy as np

    import mpccert.cli as cli
    from mpccert.errors import InvalidParameterError

    def noisy(args):
        print("partial table")
        with np.errstate(all="warn"):
            np.log(np.zeros(1))  # a numpy RuntimeWarning
        warnings.warn("something", RuntimeWarning)
        raise InvalidParameterError("outer_loop.h must be > 0; got -1.")

    monkeypatch.setattr(cli, "_cmd_certify", noisy)
    code, out, err = run(capsys, "certify", "--scenario", "paper")
    assert code == 2 and out == ""
    assert err == "mpccert: error: outer_loop.h must be > 0; got -1.\n"


def test_warnings_of_a_completed_run_are_one_line_each(capsys, monkeypatch):
    import warnings

    import mpccert.cli as cli

    def ok(args):
        print("table")
        warnings.warn("first\nsecond line", RuntimeWarning)
        warnings.warn("first\nsecond line", RuntimeWarning)
        warnings.warn("old API", DeprecationWarning)
        return 0

    monkeypatch.setattr(cli, "_cmd_certify", ok)
    code, out, err = run(capsys, "certify", "--scenario", "paper")
    assert code == 0 and out == "table\n"
    assert err == "mpccert: warning: RuntimeWarning: first second line\n"


def test_report_out_empty_and_negative_examples_rejected_before_work(capsys, monkeypatch):
    import time

    import mpccert.cli as cli

    def never(*args, **kwargs):
        raise AssertionError("the scenario was loaded")

    monkeypatch.setattr(cli, "paper_scenario", never)
    t0 = time.perf_counter()
    code, out, err = run(capsys, "report", "--scenario", "paper", "--out", "")
    assert code == 2 and err == "mpccert: error: --out must name a directory; got ''. Give e.g. --out report.\n"
    with pytest.raises(SystemExit) as info:
        main(["report", "--scenario", "paper", "--audit", "--examples", "-5"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--examples: must be between 1 and" in err
    assert time.perf_counter() - t0 < 5.0


def test_load_scenario_of_a_non_path_is_a_clear_error():
    from mpccert.errors import MpcCertError
    from mpccert.scenario import load_scenario

    with pytest.raises(MpcCertError, match=r"load_scenario needs a path.*got int 5.*parse_scenario"):
        load_scenario(5)  # type: ignore[arg-type]

def test_backend_choices_are_the_mpc_back_ends():
    from mpccert.cli import build_parser
    from mpccert.mpc import BACKENDS

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    found = 0
    for name in ("simulate", "report"):
        parser = sub.choices[name]
        action = next((a for a in parser._actions if a.dest == "backend"), None)
        if action is not None:
            assert set(action.choices) == set(BACKENDS), name
            found += 1
    assert found >= 1
