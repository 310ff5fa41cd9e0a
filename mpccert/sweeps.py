r"""Design-space and robustness sweeps on Dask, resumable: ``mpccert sweep``.

A sweep is a base scenario, axes over scenario keys (and over the keys of a
plant disturbance), and what to compute per point: the certificate, and
optionally closed loops under the paper's controllers.  Points run on a
``dask.distributed`` cluster (by default a :class:`~distributed.LocalCluster`
started for the sweep) in batches; every result is written, as it arrives,
to an SQLite database (table ``points``, one row per point keyed by a hash of
its resolved parameters), so an interrupted sweep resumes where it stopped.

The sweep file (TOML)::

    base = "paper"                       # a bundled name, or a scenario file relative to this one
    combine = "product"                  # or "zip"
    [axes]
    "outer_loop.gamma" = { grid = [0.15, 0.18, 0.19, 0.25] }
    "outer_loop.h" = { linspace = [0.02, 0.1, 9] }
    "vehicle.T_max" = { random = "uniform", low = 40.0, high = 50.0, count = 100, seed = 1 }
    [compute]
    certificate = true
    closed_loop = ["c-mpc", "d-mpc"]     # optional; cascade = true for the full cascade

``docs/sweep.md`` documents every form; :func:`load_sweep` validates a file,
:func:`run_sweep` runs it, :func:`sweep` is the Python entry point.

The module is ``mpccert.sweeps`` (plural) because the name ``mpccert.sweep``
is the function :func:`sweep`, exported by the package.  The implementation
is split in :mod:`mpccert.sweep_spec` (sweep files, axes, points),
:mod:`mpccert.sweep_engine` (evaluation, Dask, the Python API),
:mod:`mpccert.sweep_store` (SQLite, CSV, Parquet) and the private helpers
``_sweep_pool`` (the per-worker object pool), ``_sweep_disturbance`` (the
disturbed plant), ``_sweep_plot`` (maps and summaries) and
``_sweep_report`` (the section of ``mpccert report``); import from here.
"""

from __future__ import annotations

from ._sweep_disturbance import DISTURBANCE_KEYS, PlantDisturbance
from .errors import SweepEngineError, SweepError  # noqa: F401 - importable here too; documented in mpccert.errors
from ._sweep_plot import sweep_summary_markdown, write_sweep_plots
from ._sweep_pool import POOL, ObjectPool
from .sweep_engine import CONSTRAINT_TOL, WORKER_ENV, SweepResult, evaluate_point, local_cluster, run_sweep, sweep
from .sweep_spec import (
    CONTROLLER_NAMES,
    Axis,
    Compute,
    SweepPoint,
    SweepSpec,
    load_sweep,
    make_axis,
    parse_sweep,
)
from .sweep_store import ResultStore, parquet_available, write_csv, write_parquet

__all__ = [
    "Axis",
    "Compute",
    "SweepSpec",
    "SweepPoint",
    "SweepResult",
    "ResultStore",
    "PlantDisturbance",
    "ObjectPool",
    "load_sweep",
    "parse_sweep",
    "make_axis",
    "evaluate_point",
    "run_sweep",
    "local_cluster",
    "sweep",
    "write_csv",
    "write_parquet",
    "parquet_available",
    "write_sweep_plots",
    "sweep_summary_markdown",
    "DISTURBANCE_KEYS",
    "CONTROLLER_NAMES",
    "CONSTRAINT_TOL",
    "WORKER_ENV",
    "POOL",
]
