"""The certificate report: content, self-containment, and that a browser shows its figures."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from notation_helpers import assert_cites_printed_numbers

from mpccert.citations import cite
from mpccert.report import write_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


def _check_self_contained(html: str, out: Path) -> list[str]:
    srcs = re.findall(r'src="([^"]+)"', html)
    assert srcs, "the report has figures"
    for src in srcs:
        assert "://" not in src and not src.startswith("/"), f"{src} is not a relative file"
        assert (out / src).is_file(), f"{src} is missing"
        assert (out / src).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "http://" not in html and "https://" not in html
    return srcs


def test_report_without_simulation(paper, tmp_path):
    rep = write_report(paper, tmp_path, simulate=False)
    assert rep.holds
    md, html = rep.markdown.read_text(), rep.html.read_text()
    cert = paper.certify()
    for c in cert.checks:
        assert c.display_name in md and c.key in md
    assert "| status |" in md and "tolerance" in md
    for symbol in ["ρ\\*", "κ", "L_u", "λ", "Θ", cite("lambda eq"), cite("theta"), cite("h/gam cons")]:
        assert symbol in md, symbol
    assert "worst" in md and str(cert.hgamma.worst_k) in md
    srcs = _check_self_contained(html, tmp_path)
    assert {"hgamma.png", "rho.png", "polytope.png"} <= set(srcs)
    assert "Verdict: every hypothesis" in md


def test_report_marks_failing_design(paper, tmp_path):
    bad = paper.updated({"outer_loop.gamma": 0.5}, source="gamma=0.5")
    rep = write_report(bad, tmp_path, simulate=True)
    assert not rep.holds
    md = rep.markdown.read_text()
    assert "FAIL" in md and "h/γ condition" in md
    assert 'class="fail"' in rep.html.read_text()
    assert_cites_printed_numbers(md)
    # the repair section comes before the checks and names the value that repairs the h/gamma condition
    repair = md.split("## How to repair the failing checks")[1].split("## Checks")[0]
    assert "decrease γ below" in repair and "examples/repair_hgamma.py" in repair



@pytest.mark.slow
def test_full_report_renders_in_headless_chromium(paper, tmp_path):
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    rep = write_report(paper, tmp_path)
    assert rep.holds
    srcs = _check_self_contained(rep.html.read_text(), tmp_path)
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--allow-file-access-from-files",
             "--virtual-time-budget=5000"]
    dom = subprocess.run([CHROMIUM, *flags, "--dump-dom", rep.html.as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    m = re.search(r'data-images-loaded="(\d+)/(\d+)"', dom)
    assert m, "the load script did not run"
    assert m.group(1) == m.group(2) == str(len(srcs)), m.group(0)
    shot = tmp_path / "screenshot.png"
    subprocess.run([CHROMIUM, *flags, "--window-size=1280,2000", f"--screenshot={shot}", rep.html.as_uri()],
                   capture_output=True, timeout=120, check=True)
    assert shot.is_file() and shot.stat().st_size > 20_000


def test_report_with_audit_section(paper, tmp_path):
    rep = write_report(paper, tmp_path, simulate=False, audit=True, audit_examples=5)
    md = rep.markdown.read_text()
    assert "## Property audit" in md and "Lemma 4" in md
    assert rep.holds


def _guide_positions(headings):
    guide = (Path(__file__).parent.parent / "docs" / "getting-started.md").read_text()
    reading = guide.split("## Reading it")[1].split("\n## ")[0]
    return [reading.find(f"**{h}") for h in headings]


def test_report_first_screen_and_the_guide(paper, tmp_path):
    """The first screen has the rho(t) figure; docs/getting-started.md lists the sections in the report's order."""
    rep = write_report(paper, tmp_path, simulate=False)
    md = rep.markdown.read_text()
    first = md.splitlines()[:40]
    assert any(line.startswith("![") and "(rho.png)" in line for line in first)
    assert md.index("(rho.png)") < md.index("## Checks")
    headings = [line[3:] for line in md.splitlines() if line.startswith("## ")]
    positions = _guide_positions(headings)
    assert all(p >= 0 for p in positions), dict(zip(headings, positions))
    assert positions == sorted(positions), headings


@pytest.mark.slow
def test_report_closed_loop_section_in_words_and_in_the_guide(paper, tmp_path):
    rep = write_report(paper, tmp_path, simulate=True)
    md = rep.markdown.read_text()
    assert_cites_printed_numbers(md)
    loop = md.split("## Closed loop (outer loop)")[1]
    para = loop.split("\n\n")[1]
    assert "position error p̃(0)" in para and " m/s²" in para and "[ " not in para and "-0." not in para
    assert "(allowance 1e-06)" in loop
    headings = [line[3:] for line in md.splitlines() if line.startswith("## ")]
    positions = _guide_positions(headings)
    assert all(p >= 0 for p in positions) and positions == sorted(positions), dict(zip(headings, positions))
