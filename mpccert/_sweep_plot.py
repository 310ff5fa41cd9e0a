"""Maps, histograms and a Markdown summary of a sweep's results (``mpccert sweep-plot DIR``)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["write_sweep_plots", "sweep_summary_markdown", "flip_points", "controller_outcomes", "check_failures",
           "flag_flips", "load_results"]


def load_results(out_dir: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The stored sweep description and its records in sweep order (raises SweepError without a database)."""
    from .sweep_spec import SweepError
    from .sweep_store import ResultStore

    db = out_dir / "results.sqlite"
    if not db.exists():
        raise SweepError(f"{db} does not exist; run a sweep with this output directory first.")
    with ResultStore(db) as st:
        spec = st.meta("spec") or {}
        recs = st.records()
    recs.sort(key=lambda r: r.get("index", 0))
    return spec, recs


def _num(v: Any) -> float:
    if v is None or isinstance(v, (str, bytes)):
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _varying(spec: dict[str, Any], recs: Sequence[dict[str, Any]]) -> list[str]:
    keys = [a["key"] for a in spec.get("axes", [])]
    return [k for k in keys if len({repr(r.get(k)) for r in recs}) > 1]


def _default_metric(spec: dict[str, Any]) -> str:
    comp = spec.get("compute", {})
    if comp.get("certificate", True):
        return "rho_star"
    return f"{comp['closed_loop'][0]}.rmse_combined"


def flip_points(recs: Sequence[dict[str, Any]], key: str, flag: str) -> list[tuple[Any, Any]]:
    """Consecutive values of ``key`` (sorted) between which ``flag`` changes: ``[(before, after), ...]``."""
    rows = sorted((r for r in recs if r.get(flag) is not None and not isinstance(r.get(key), str)),
                  key=lambda r: r[key])
    out = []
    for a, b in zip(rows, rows[1:]):
        if bool(a[flag]) != bool(b[flag]):
            out.append((a[key], b[key]))
    return out


def _figure(size: tuple[float, float]) -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=size)


def _edges(v: np.ndarray) -> np.ndarray:
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _outline(ax: Any, xs: np.ndarray, ys: np.ndarray, ok: np.ndarray) -> None:
    """Draw the boundary of the certified cells (cell edges between a certified and an uncertified cell)."""
    ex, ey = _edges(xs), _edges(ys)
    pad = np.zeros((ok.shape[0] + 2, ok.shape[1] + 2), dtype=bool)
    pad[1:-1, 1:-1] = ok
    for i in range(ok.shape[0]):
        for j in range(ok.shape[1]):
            if not ok[i, j]:
                continue
            if not pad[i, j + 1]:      # below
                ax.plot([ex[j], ex[j + 1]], [ey[i], ey[i]], "w-", lw=2.5)
            if not pad[i + 1, j + 2]:  # right
                ax.plot([ex[j + 1], ex[j + 1]], [ey[i], ey[i + 1]], "w-", lw=2.5)
            if not pad[i + 2, j + 1]:  # above
                ax.plot([ex[j], ex[j + 1]], [ey[i + 1], ey[i + 1]], "w-", lw=2.5)
            if not pad[i + 1, j]:      # left
                ax.plot([ex[j], ex[j]], [ey[i], ey[i + 1]], "w-", lw=2.5)


def _heatmap(recs: Sequence[dict[str, Any]], kx: str, ky: str, metric: str, path: Path) -> Path:
    import matplotlib.pyplot as plt

    xs = sorted({r[kx] for r in recs})
    ys = sorted({r[ky] for r in recs})
    fig, ax = _figure((6.4, 4.8))
    if len(xs) * len(ys) == len(recs):  # a full grid: image and contour
        Z = np.full((len(ys), len(xs)), np.nan)
        H = np.full((len(ys), len(xs)), np.nan)
        for r in recs:
            i, j = ys.index(r[ky]), xs.index(r[kx])
            Z[i, j] = _num(r.get(metric))
            H[i, j] = 1.0 if r.get("holds") else 0.0
        X, Y = np.meshgrid(xs, ys)
        pc = ax.pcolormesh(X, Y, np.ma.masked_invalid(Z), shading="nearest", cmap="viridis")
        fig.colorbar(pc, ax=ax, label=metric)
        _outline(ax, np.asarray(xs, float), np.asarray(ys, float), H > 0.5)
        ax.plot(X[H > 0.5], Y[H > 0.5], "o", mfc="none", mec="white", ms=5, label="certificate holds")
    else:  # scattered (random) points
        x = np.array([_num(r[kx]) for r in recs])
        y = np.array([_num(r[ky]) for r in recs])
        z = np.array([_num(r.get(metric)) for r in recs])
        ok = np.array([bool(r.get("holds")) for r in recs])
        sc = ax.scatter(x, y, c=z, cmap="viridis", s=30)
        fig.colorbar(sc, ax=ax, label=metric)
        ax.scatter(x[ok], y[ok], facecolors="none", edgecolors="k", s=70, label="certificate holds")
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    ax.set_title(f"{metric}; outlined: where the certificate holds")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _line(recs: Sequence[dict[str, Any]], kx: str, metrics: Sequence[str], path: Path) -> Path:
    import matplotlib.pyplot as plt

    rows = sorted((r for r in recs if not isinstance(r.get(kx), str)), key=lambda r: r[kx])
    x = [r[kx] for r in rows]
    fig, axes = plt.subplots(len(metrics), 1, figsize=(6.4, 2.4 * len(metrics) + 0.6), sharex=True, squeeze=False)
    flips = flip_points(rows, kx, "holds")
    for ax, m in zip(axes[:, 0], metrics):
        ax.plot(x, [_num(r.get(m)) for r in rows], "o-", ms=3)
        ax.set_ylabel(m, fontsize=8)
        for a, b in flips:
            ax.axvline(0.5 * (a + b), color="r", ls="--", lw=1)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel(kx)
    axes[0, 0].set_title("dashed: where the certificate flips" if flips else "the certificate does not flip on this axis",
                         fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _histograms(recs: Sequence[dict[str, Any]], controllers: Sequence[str], path: Path,
                T_max: float | None = None) -> Path:
    import matplotlib.pyplot as plt

    quantities = [("rmse_combined", "combined RMSE [m]"), ("min_ball_margin", "min ball margin [m/s²]"),
                  ("max_thrust", "max thrust [m/s²]")]
    fig, axes = plt.subplots(1, len(quantities), figsize=(4.0 * len(quantities), 3.4), squeeze=False)
    for ax, (q, label) in zip(axes[0], quantities):
        for c in controllers:
            v = np.array([_num(r.get(f"{c}.{q}")) for r in recs])
            v = v[np.isfinite(v)]
            if v.size:
                kept = _kept_fraction(recs, c)
                ax.hist(v, bins=min(30, max(5, v.size // 5)), alpha=0.55, label=f"{c} (kept all: {kept:.0%})")
        if q == "max_thrust" and T_max is not None:
            ax.axvline(T_max, color="r", ls="--", lw=1.2, label=f"T_max = {T_max:g}")
        ax.set_xlabel(label)
        ax.legend(fontsize=7)
    fig.suptitle("robustness runs; 'kept all' = fraction of runs that kept every constraint", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _kept_fraction(recs: Sequence[dict[str, Any]], c: str) -> float:
    flags = [r.get(f"{c}.constraints_kept") for r in recs if r.get(f"{c}.constraints_kept") is not None]
    return sum(bool(f) for f in flags) / len(flags) if flags else math.nan


def controller_outcomes(spec: dict[str, Any], recs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per controller: runs, constraints kept, certified, certified yet violated, combined RMSE median and range."""
    out = []
    for c in spec.get("compute", {}).get("closed_loop", []):
        flags = [r for r in recs if r.get(f"{c}.constraints_kept") is not None]
        rm = np.array([_num(r.get(f"{c}.rmse_combined")) for r in flags])
        rm = rm[np.isfinite(rm)]
        row = {"controller": c, "runs": len(flags),
               "kept": sum(1 for r in flags if r[f"{c}.constraints_kept"]),
               "certified": sum(1 for r in flags if r.get(f"{c}.certified")),
               "violated_certified": sum(1 for r in flags if r.get(f"{c}.violated_certified")),
               "rmse_median": float(np.median(rm)) if rm.size else None,
               "rmse_min": float(rm.min()) if rm.size else None, "rmse_max": float(rm.max()) if rm.size else None}
        for sub in ("cascade.",):
            cf = [r for r in recs if r.get(f"{c}.{sub}constraints_kept") is not None]
            if cf:
                row["cascade_runs"] = len(cf)
                row["cascade_kept"] = sum(1 for r in cf if r[f"{c}.{sub}constraints_kept"])
        out.append(row)
    return out


def check_failures(spec: dict[str, Any], recs: Sequence[dict[str, Any]]) -> list[tuple[str, int, str]]:
    """Each check that fails somewhere: (check key, points failing, the first failing point's axis values)."""
    keys = [a["key"] for a in spec.get("axes", [])]
    check_keys = sorted({k[:-6] for r in recs for k in r if k.startswith("check.") and k.endswith(".holds")},
                        key=lambda k: min((i for i, r in enumerate(recs) if f"{k}.holds" in r), default=0))
    out = []
    for ck in check_keys:
        bad = [r for r in recs if r.get(f"{ck}.holds") is False]
        if bad:
            out.append((ck[6:], len(bad), ", ".join(f"{k} = {bad[0].get(k)}" for k in keys)))
    return out


def flag_flips(spec: dict[str, Any], recs: Sequence[dict[str, Any]]) -> tuple[str | None, list[str]]:
    """The ordered axis and, per flag (certificate, certified, constraints kept), where it flips along it."""
    grid_keys = {a["key"] for a in spec.get("axes", []) if a.get("kind") == "grid"}
    varying = [k for k in _varying(spec, recs) if all(isinstance(r.get(k), (int, float)) for r in recs)]
    # flips along an axis mean something for an ordered grid, not for random draws (Monte Carlo)
    if not (varying and varying[0] in grid_keys and not spec.get("disturbed") and (
            len(varying) == 1 or spec.get("combine") == "zip")):
        return None, []
    flags = (["holds"] if spec.get("compute", {}).get("certificate", True) else []) + [
        f"{c}.{f}" for c in spec.get("compute", {}).get("closed_loop", []) for f in ("certified", "constraints_kept")]
    lines = []
    for flag in flags:
        flips = flip_points(recs, varying[0], flag)
        if flips:
            lines.append(f"{flag} flips on {varying[0]} between: " + "; ".join(f"{a:g} and {b:g}" for a, b in flips))
    return varying[0], lines


def sweep_summary_markdown(spec: dict[str, Any], recs: Sequence[dict[str, Any]]) -> str:
    """A short Markdown summary: counts, where each check first fails, closed-loop outcomes, slowest points."""
    keys = [a["key"] for a in spec.get("axes", [])]
    n = len(recs)
    errs = [r for r in recs if r.get("error")]
    lines = [f"# Sweep summary: {spec.get('source', '?')}", "",
             f"- points: {n} (of {spec.get('points', n)} in the sweep), raised: {len(errs)}"]
    if spec.get("compute", {}).get("certificate", True):
        holds = sum(1 for r in recs if r.get("holds") is True)
        lines.append(f"- certificate holds: {holds} of {n}")
    for row in controller_outcomes(spec, recs):
        c, runs, kept = row["controller"], row["runs"], row["kept"]
        med = (f"{row['rmse_median']:.4g} m (range {row['rmse_min']:.4g} to {row['rmse_max']:.4g})"
               if row["rmse_median"] is not None else "n/a")
        lines.append(f"- {c}: {runs} runs, constraints kept in {kept} ({kept / max(runs, 1):.1%}); "
                     f"certified: {row['certified']}; certified yet violated: {row['violated_certified']}; "
                     f"combined RMSE median {med}")
        if "cascade_runs" in row:
            lines.append(f"- {c} cascade: {row['cascade_runs']} runs, constraints kept in {row['cascade_kept']} "
                         f"({row['cascade_kept'] / max(row['cascade_runs'], 1):.1%})")
    fails = check_failures(spec, recs)
    if fails:
        lines += ["", "## Checks that fail", "", "| check | points failing | first failing point (sweep order) |",
                  "|---|---:|---|", *(f"| {c} | {k} | {w} |" for c, k, w in fails)]
    axis, flips = flag_flips(spec, recs)
    if flips:
        lines += ["", f"## Where a flag flips along {axis}", "", *(f"- {f}" for f in flips)]
    if errs:
        lines += ["", "## Points that raised", "", "| point | error |", "|---|---|"]
        for r in errs[:10]:
            lines.append(f"| {', '.join(f'{k} = {r.get(k)}' for k in keys)} | {str(r['error'])[:200]} |")
    slow = sorted(recs, key=lambda r: -_num(r.get("wall_s")))[:5]
    if slow:
        lines += ["", "## Slowest points", "", "| point | wall [s] |", "|---|---:|"]
        lines += [f"| {', '.join(f'{k} = {r.get(k)}' for k in keys) or r['point_id']} | {_num(r.get('wall_s')):.3g} |"
                  for r in slow]
    return "\n".join(lines) + "\n"


def write_sweep_plots(out_dir: str | Path, *, metric: str | None = None) -> list[Path]:
    """Write the sweep's figures and ``summary.md`` into its output directory.

    Two varying axes: ``map.png``, a heatmap of ``metric`` with the certified
    region outlined.  One varying axis: ``line.png``, the metric (and each
    closed loop's combined RMSE) against it, with where the certificate
    flips.  Disturbed (Monte Carlo) sweeps: ``histograms.png`` and the
    fraction of runs that kept every constraint.  Always ``summary.md``.

    Parameters
    ----------
    out_dir : path
        The sweep's ``--out`` directory (with ``results.sqlite``).
    metric : str, optional
        A column; default ``rho_star`` (or the first controller's
        ``rmse_combined`` when no certificate was computed).

    Returns
    -------
    list of Path
    """
    from .sweep_spec import SweepError

    out = Path(out_dir)
    spec, recs = load_results(out)
    metric = metric or _default_metric(spec)
    if recs and not any(metric in r for r in recs):
        cols = sorted({k for r in recs for k in r})
        raise SweepError(f"metric {metric!r} is not a column of {out / 'results.csv'}; columns include: "
                         f"{', '.join(c for c in cols if not c.startswith('check.'))[:600]}.")
    files: list[Path] = []
    controllers = spec.get("compute", {}).get("closed_loop", [])
    ok = list(recs)  # points that raised are drawn as gaps (their metrics are None)
    varying = _varying(spec, ok)
    numeric = [k for k in varying if all(isinstance(r.get(k), (int, float)) for r in ok)]
    if spec.get("disturbed") and controllers:
        t_axis = any(a["key"] == "vehicle.T_max" for a in spec.get("axes", []))
        files.append(_histograms(ok, controllers, out / "histograms.png", None if t_axis else spec.get("T_max")))
    elif spec.get("combine") == "zip" and numeric:  # one dimension, however many axes move along it
        metrics = [metric] + [f"{c}.rmse_combined" for c in controllers if f"{c}.rmse_combined" != metric]
        files.append(_line(ok, numeric[0], metrics, out / "line.png"))
    elif len(varying) == 2 and len(numeric) == 2:
        files.append(_heatmap(ok, varying[0], varying[1], metric, out / "map.png"))
    elif len(varying) == 1 and numeric:
        metrics = [metric] + [f"{c}.rmse_combined" for c in controllers if f"{c}.rmse_combined" != metric]
        files.append(_line(ok, varying[0], metrics, out / "line.png"))
    md = out / "summary.md"
    md.write_text(sweep_summary_markdown(spec, recs), encoding="utf-8")
    files.append(md)
    return files
