"""The sweep section of ``mpccert report`` (``mpccert report --sweep DIR``).

:func:`sweep_blocks` reads a finished (or interrupted) sweep's output
directory, draws its map or line or histograms again (``mpccert sweep-plot``)
and returns report blocks: what was swept, how many points hold the
certificate, each controller's closed-loop outcomes, the checks that fail
and where a flag flips, with the figure copied beside the report (the report
stays self-contained).  It says how many of the sweep's points are stored,
so a partial sweep is reported as partial.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

__all__ = ["sweep_blocks"]


def _fmt(v: Any) -> str:
    return "n/a" if v is None else f"{v:.4g}"


def sweep_blocks(sweep_dir: str | Path, out_dir: str | Path) -> tuple[list[Any], list[Path]]:
    """The report blocks and copied figures of the sweep in ``sweep_dir``.

    Parameters
    ----------
    sweep_dir : path
        A sweep's ``--out`` directory (with ``results.sqlite``).
    out_dir : path
        The report's directory; the sweep's figure is copied there as
        ``sweep_<name>.png``.

    Returns
    -------
    blocks : list
        Report blocks (:mod:`mpccert.report`).
    figures : list of Path
        The copied figures.

    Raises
    ------
    SweepError
        If ``sweep_dir`` holds no results database.
    """
    from ._sweep_plot import check_failures, controller_outcomes, flag_flips, load_results, write_sweep_plots
    from .report import _Figure, _Heading, _Para, _Table

    src, out = Path(sweep_dir), Path(out_dir)
    spec, recs = load_results(src)
    files = write_sweep_plots(src)
    n, total = len(recs), spec.get("points", len(recs))
    errs = sum(1 for r in recs if r.get("error"))
    axes = spec.get("axes", [])
    ax_text = "; ".join(
        f"{a['key']} ({a.get('kind', 'grid')}, {len(a.get('values', []))} values"
        + (f", {min(a['values']):g} to {max(a['values']):g})" if a.get("values") and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in a["values"]) else ")")
        for a in axes) or "no axes"
    blocks: list[Any] = [
        _Heading(f"Sweep: {spec.get('source', src.name)}"),
        _Para(f"Base scenario {spec.get('base', '?')}, {spec.get('combine', 'product')} of: {ax_text}."
              + (" The plants are disturbed (robustness Monte Carlo); the controllers keep the nominal model."
                 if spec.get("disturbed") else "")),
        _Para(f"Points stored: {n} of {total}" + (" (the sweep is incomplete: re-run it to finish)" if n < total else "")
              + f"; points that raised: {errs}."
              + (f" Certificate holds at {sum(1 for r in recs if r.get('holds') is True)} of {n} points."
                 if spec.get("compute", {}).get("certificate", True) else "")),
    ]
    outcomes = controller_outcomes(spec, recs)
    if outcomes:
        rows = tuple((o["controller"], str(o["runs"]), f"{o['kept']} ({o['kept'] / max(o['runs'], 1):.1%})",
                      str(o["certified"]), str(o["violated_certified"]), _fmt(o["rmse_median"]),
                      f"{_fmt(o['rmse_min'])} to {_fmt(o['rmse_max'])}",
                      f"{o['cascade_kept']} of {o['cascade_runs']}" if "cascade_runs" in o else "-")
                     for o in outcomes)
        blocks.append(_Table(("controller", "runs", "constraints kept", "certified", "certified yet violated",
                              "RMSE median [m]", "RMSE range [m]", "cascade kept"), rows,
                             tuple(o["violated_certified"] > 0 for o in outcomes)))
    fails = check_failures(spec, recs)
    if fails:
        blocks.append(_Table(("check", "points failing", "first failing point"),
                             tuple((c, str(k), w) for c, k, w in fails), tuple(True for _ in fails)))
    _, flips = flag_flips(spec, recs)
    if flips:
        blocks.append(_Para("Where a flag flips: " + "; ".join(flips) + "."))
    figures = []
    for f in files:
        if f.suffix == ".png":
            dest = out / f"sweep_{f.name}"
            shutil.copyfile(f, dest)
            figures.append(dest)
            blocks.append(_Figure(dest.name, f"sweep {f.stem} ({src.name})"))
    return blocks, figures
