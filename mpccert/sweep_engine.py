r"""The sweep engine: points evaluated in batches on Dask (or serially), results stored as they arrive.

Part of :mod:`mpccert.sweeps`.  A task (:func:`_run_batch`) evaluates a batch
of points on one worker; the worker parses the base scenario once and keeps
the heavy objects (the reference with its lambdified functions, the thrust
margin, the model, the polytope) in its pool (:mod:`mpccert._sweep_pool`), so
a point whose axes leave their inputs unchanged reuses them.
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ._sweep_disturbance import PlantDisturbance
from ._sweep_pool import POOL
from .scenario import Scenario, parse_scenario
from .sweep_spec import Compute, SweepEngineError, SweepError, SweepPoint, SweepSpec, _parse_compute, parse_sweep
from .sweep_store import ResultStore, parquet_available, write_csv, write_parquet

__all__ = ["SweepResult", "evaluate_point", "run_sweep", "sweep", "local_cluster", "CONSTRAINT_TOL", "WORKER_ENV", "QUIET_CONFIG"]

def _slug(text: str) -> str:
    out = []
    for ch in text.lower():
        out.append(ch if ch.isalnum() else "_")
    s = "_".join(filter(None, "".join(out).split("_")))
    return s[:48]


def _err(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {msg}"[:500]


def _finite(v: Any) -> Any:
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _certificate_metrics(cert: Any, prefix: str = "") -> dict[str, Any]:
    hg = cert.hgamma
    rec: dict[str, Any] = {
        f"{prefix}holds": bool(cert.holds),
        f"{prefix}rho_star": cert.rho_star,
        f"{prefix}kappa": cert.kappa,
        f"{prefix}lambda": cert.lam,
        f"{prefix}theta": cert.theta,
        f"{prefix}u_max": cert.u_max,
    }
    if not prefix:
        rec.update({
            "hgamma_holds": bool(hg.holds), "hgamma_margin": hg.margin, "hgamma_worst_k": int(hg.worst_k),
            "hgamma_min_ratio": hg.min_ratio, "hgamma_bound": hg.bound,
            "n_failed": len(cert.failed),
            "failed_checks": "; ".join(c.name for c in cert.failed),
        })
        for c in cert.checks:
            key = getattr(c, "key", None) or _slug(c.name)
            rec[f"check.{key}"] = c.value
            rec[f"check.{key}.holds"] = bool(c.holds)
            status = getattr(c, "status", None)
            if status is not None:
                rec[f"check.{key}.status"] = str(status)
    return {k: _finite(v) for k, v in rec.items()}


CONSTRAINT_TOL = 1e-6
"""Slack [m/s^2] on the constraints of ``constraints_kept`` (as :meth:`SimulationResult.checks`)."""


def _closed_loop_metrics(result: Any, prefix: str, T_max: float, delta: float,
                         thrust_gain: float = 1.0) -> dict[str, Any]:
    r"""Figures of an outer-loop or cascade run.

    ``constraints_kept``: the physical constraints, the thrust band
    :math:`\delta \le T(t) \le T_{\max}` (eq. constraint) and the ball
    :math:`\|a_d(t)\| \le \rho(t)` (eq. TV cons coupled), inter-sample, with
    :data:`CONSTRAINT_TOL` slack; ``polytope_kept``: Lemma 1's
    :math:`a_d(t) \in \rho_{0|k}\mathcal P`, reported apart because the QP
    solver meets it only to a few 1e-6 m/s^2 (docs/paper-notes.md, note 42).
    """
    tol = CONSTRAINT_TOL
    # the plant's thrust: a cascade reports the commanded thrust, which a thrust-gain mismatch scales
    # (the disturbed outer loop already reports the plant's)
    T_lo, T_hi = thrust_gain * result.min_thrust, thrust_gain * result.max_thrust
    kept = (T_lo >= delta - tol and T_hi <= T_max + tol and result.min_ball_margin >= -tol)
    rec = {
        f"{prefix}rmse_x": float(result.rmse[0]), f"{prefix}rmse_y": float(result.rmse[1]),
        f"{prefix}rmse_z": float(result.rmse[2]), f"{prefix}rmse_combined": result.rmse_combined,
        f"{prefix}min_ball_margin": result.min_ball_margin, f"{prefix}min_polytope_margin": result.min_polytope_margin,
        f"{prefix}min_thrust": T_lo, f"{prefix}max_thrust": T_hi,
        f"{prefix}fallbacks": int(result.fallbacks), f"{prefix}inaccurate": int(result.inaccurate),
        f"{prefix}constraints_kept": bool(kept), f"{prefix}polytope_kept": bool(result.min_polytope_margin >= -tol),
        f"{prefix}checks_hold": bool(all(c.holds for c in result.checks())),
        f"{prefix}wall_s": float(result.wall_s),
    }
    return {k: _finite(v) for k, v in rec.items()}


def evaluate_point(base: Scenario, point: SweepPoint, compute: Compute) -> dict[str, Any]:
    """Compute one point's record (never raises for the point's own failures).

    Parameters
    ----------
    base : Scenario
    point : SweepPoint
    compute : Compute

    Returns
    -------
    dict
        The axis values, ``point_id``, ``index``, the metrics (see
        ``docs/sweep.md``), ``error`` (``None``, or ``"<stage>: <class>:
        <message>"`` of the first failure), ``error_class``, ``wall_s`` and ``cpu_s`` (the CPU time of
        the thread that evaluated the point, :func:`time.thread_time`, less sensitive than
        ``wall_s`` to other load on the machine).
    """
    t0, c0 = time.perf_counter(), time.thread_time()
    rec: dict[str, Any] = {"point_id": point.point_id, "index": point.index}
    for k, v in point.params.items():
        rec[k] = json.dumps(v) if isinstance(v, (list, tuple, dict)) else v
    errors: list[tuple[str, BaseException]] = []
    scenario = None
    try:
        scenario = POOL.updated(base, point.changes, source=f"{base.source} point {point.index}" if point.changes
                                else base.source)
        POOL.prime(scenario)
    except Exception as exc:  # the point's failure is data, not a crash
        errors.append(("building the scenario", exc))
    if scenario is not None and compute.certificate:
        try:
            rec.update(_certificate_metrics(scenario.certify()))
        except Exception as exc:
            errors.append(("certificate", exc))
    if scenario is not None and compute.closed_loop:
        dist = PlantDisturbance(**point.disturbance) if point.disturbance is not None else None
        for name in compute.closed_loop:
            pre = f"{name}."
            try:
                ccert = scenario.controller_certificate(name)
                rec[f"{pre}certified"] = bool(ccert.holds)
                rec[f"{pre}rho_star"] = _finite(ccert.rho_star)
                # from [simulation]'s initial condition (docs/paper-notes.md, note 55)
                res = scenario.simulate(name, backend=compute.backend, disturbance=dist)
                T_max, delta = scenario["vehicle.T_max"], scenario["outer_loop.delta"]
                rec.update(_closed_loop_metrics(res, pre, T_max, delta))
                rec[f"{pre}violated_certified"] = bool(ccert.holds and not rec[f"{pre}constraints_kept"])
            except Exception as exc:
                rec[f"{pre}error"] = _err(exc)
                errors.append((f"{name} closed loop", exc))
                continue
            if compute.cascade:
                try:
                    cres = scenario.cascade(name, backend=compute.backend, disturbance=dist)
                    rec.update(_closed_loop_metrics(cres, f"{pre}cascade.", T_max, delta,
                                                    dist.thrust_gain if dist is not None else 1.0))
                    rec[f"{pre}cascade.violated_certified"] = bool(
                        ccert.holds and not rec[f"{pre}cascade.constraints_kept"])
                except Exception as exc:
                    rec[f"{pre}cascade.error"] = _err(exc)
                    errors.append((f"{name} cascade", exc))
    if errors:
        stage, exc = errors[0]
        rec["error"] = f"{stage}: {_err(exc)}"
        rec["error_class"] = type(exc).__name__
    else:
        rec["error"] = None
        rec["error_class"] = None
    rec["wall_s"] = time.perf_counter() - t0
    rec["cpu_s"] = time.thread_time() - c0
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return rec


def _run_batch(base_dict: dict[str, Any], source: str, compute: dict[str, Any],
               points: list[tuple[int, dict[str, Any], str, dict[str, Any], Any]]) -> list[dict[str, Any]]:
    """A task: evaluate a batch of points on one worker (the base is parsed and primed once per worker)."""
    import warnings

    base = POOL.base(base_dict, source)
    comp = _parse_compute(compute)
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for index, params, pid, changes, dist in points:
            out.append(evaluate_point(base, SweepPoint(index, params, pid, changes, dist), comp))
    return out


# ---------------------------------------------------------------- engine
@dataclass
class SweepResult:
    """The table of a sweep.

    Attributes
    ----------
    records : list of dict
        One record per point, in sweep order (see ``docs/sweep.md`` for the
        columns).
    spec : SweepSpec
    out : Path or None
        The output directory (``results.sqlite``, ``results.csv``), if any.
    computed : int
        Points computed by this call.
    skipped : int
        Points found already finished in the database and not recomputed.
    wall_s : float
        Wall time of the call [s].
    workers : int
        Dask workers used (0 for the serial engine).
    """

    records: list[dict[str, Any]]
    spec: SweepSpec
    out: Path | None = None
    computed: int = 0
    skipped: int = 0
    wall_s: float = 0.0
    workers: int = 0

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self) -> Any:
        return iter(self.records)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.records[i]

    @property
    def errors(self) -> list[dict[str, Any]]:
        """The records of points that raised."""
        return [r for r in self.records if r.get("error")]

    def column(self, key: str) -> list[Any]:
        """One column, in sweep order (None where a record lacks it)."""
        return [r.get(key) for r in self.records]

    def dataframe(self) -> Any:
        """The records as a :class:`pandas.DataFrame` (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SweepResult.dataframe() needs pandas: python -m pip install pandas") from None
        return pd.DataFrame.from_records(self.records)


def _batches(items: list[Any], size: int) -> list[list[Any]]:
    return [items[i:i + size] for i in range(0, len(items), size)]


def _default_batch_size(n: int, workers: int, heavy: bool = False) -> int:
    # about four tasks per worker for load balance, at most 8 certificate points (tens of ms each) per task;
    # a closed-loop point (about a second) is a task of its own: a task costs the engine a few ms, while a
    # batch of two left one worker idle for up to a point at the end of a sweep (issue 14: 16 points on
    # 2 workers; see benchmarks/sweep_scaling.py and docs/sweep.md, "Throughput")
    if heavy:
        return 1
    return max(1, min(8, math.ceil(n / max(1, 4 * workers))))


def run_sweep(
    spec: SweepSpec,
    out: str | Path | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    engine: str = "dask",
    batch_size: int | None = None,
    resume: bool = True,
    progress: Callable[[int, int, float], None] | None = None,
) -> SweepResult:
    """Run a sweep; results go to ``out/results.sqlite`` as they arrive, then ``results.csv`` (and ``results.parquet`` with pyarrow).

    Parameters
    ----------
    spec : SweepSpec
    out : path, optional
        Output directory; without it results are kept in memory only.
    workers : int, optional
        Workers of the LocalCluster started for the sweep; default the number
        of cores.  Not allowed with ``scheduler`` or ``client``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``).
    client : distributed.Client, optional
        An existing client (its cluster is used and left running).
    engine : {"dask", "serial"}, optional
        ``"serial"`` evaluates in this process (no Dask), same records.
    batch_size : int, optional
        Points per task; default about four tasks per worker, at most 8
        (certificate-only), and one point per task with closed loops.
    resume : bool, optional
        Skip points already in the database (default).  ``False`` refuses to
        reuse a directory that already has results.
    progress : callable, optional
        ``progress(done, total, elapsed_s)`` after every finished task.

    Returns
    -------
    SweepResult
    """
    t0 = time.perf_counter()
    if engine not in ("dask", "serial"):
        raise SweepError(f"engine must be 'dask' or 'serial'; got {engine!r}.")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"workers must be an integer >= 1; got {workers!r}.")
    if workers is not None and (scheduler or client is not None):
        raise SweepError("workers applies to the LocalCluster the sweep starts; not with scheduler or client.")
    if scheduler is not None and client is not None:
        raise SweepError("give scheduler or client, not both.")
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1):
        raise SweepError(f"batch_size must be an integer >= 1; got {batch_size!r}.")
    points = spec.points()
    store = None
    if out is not None:
        out = Path(out)
        store = ResultStore(out / "results.sqlite")
        if not resume and store.count():
            n = store.count()
            store.close()
            raise SweepError(
                f"{out} already holds {n} results; resume (the default) or choose a new output directory."
            )
        store.set_meta("spec", spec.to_dict())
    done = store.done() if store is not None else set()
    todo = [p for p in points if p.point_id not in done]
    run_id = uuid.uuid4().hex[:12]
    mem: dict[str, dict[str, Any]] = {}
    total = len(todo)
    finished = 0
    n_workers = 0
    base_dict = spec.base.to_dict()
    compute = spec.compute.to_dict()

    def arrived(records: list[dict[str, Any]]) -> None:
        nonlocal finished
        if store is not None:
            store.write(records, run_id)
        for r in records:
            mem[r["point_id"]] = {**r, "run_id": run_id}
        finished += len(records)
        if progress is not None:
            progress(finished, total, time.perf_counter() - t0)

    payload = [(p.index, p.params, p.point_id, p.changes, p.disturbance) for p in todo]
    try:
        if todo and engine == "serial":
            size = batch_size or _default_batch_size(len(todo), 1, bool(spec.compute.closed_loop))
            for chunk in _batches(payload, size):
                arrived(_run_batch(base_dict, spec.base.source, compute, chunk))
        elif todo:
            n_workers = _run_dask(payload, base_dict, spec.base.source, compute, arrived,
                                  workers=workers, scheduler=scheduler, client=client, batch_size=batch_size)
    finally:
        if store is not None:
            recs = store.records([p.point_id for p in points])
            first = ["point_id", *spec.keys, "holds", "rho_star", "hgamma_holds", "hgamma_margin", "hgamma_worst_k",
                     "error", "wall_s"]
            try:
                write_csv(recs, out / "results.csv", first=first)  # type: ignore[operator]
                if parquet_available():
                    write_parquet(recs, out / "results.parquet", first=first)  # type: ignore[operator]
            finally:
                store.close()
    if store is not None:
        with ResultStore(out / "results.sqlite") as st:  # type: ignore[operator]
            records = st.records([p.point_id for p in points])
    else:
        records = [mem[p.point_id] for p in points if p.point_id in mem]
    return SweepResult(records, spec, Path(out) if out is not None else None, finished, len(points) - total,
                       time.perf_counter() - t0, n_workers)


WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""Environment of the worker processes of :func:`local_cluster`: one BLAS/OpenMP thread per worker."""


QUIET_CONFIG = {
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Dask settings of :func:`local_cluster`: its periodic background work, less often.

Every Dask process runs an event-loop tick monitor (default every 20 ms), a
memory monitor (100 ms) and a system monitor (500 ms), and every worker a
statistical profiler (10 ms).  Measured on this project's 2-core machine
(issue 14): an idle worker burnt 2.5 % of a core with the profiler off and
4.8 % with it on, the process holding the scheduler and the nannies 3.8 %;
with these settings and no profiler, 0.55 % and 1.0 %.  On two cores with
two workers that is the difference between about 7 % and 1 % of the machine
taken from the points.
"""


def local_cluster(workers: int, *, profile: bool = False, **kwargs: Any) -> Any:
    """The :class:`~distributed.LocalCluster` a sweep starts: ``workers`` processes of one thread each.

    Parameters
    ----------
    workers : int
        Worker processes.
    profile : bool, optional
        Keep Dask's statistical profiler in the workers (default off: it
        samples every thread's stack every 10 ms, CPU time the points pay
        for; see ``benchmarks/sweep_scaling.py`` and docs/sweep.md).
    **kwargs
        Passed to :class:`~distributed.LocalCluster`.

    Returns
    -------
    distributed.LocalCluster
        Bound to the loopback address, without dashboards; BLAS and OpenMP
        limited to one thread per worker (:data:`WORKER_ENV`), so two
        workers on two cores do not oversubscribe them, and Dask's periodic
        background work relaxed (:data:`QUIET_CONFIG`).
    """
    import warnings

    import dask
    from distributed import LocalCluster

    opts: dict[str, Any] = dict(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                dashboard_address=None, silence_logs=50, worker_dashboard_address=None,
                                env=dict(WORKER_ENV))
    opts.update(kwargs)
    with warnings.catch_warnings(), dask.config.set({"distributed.worker.profile.enabled": bool(profile),
                                                     **QUIET_CONFIG}):
        # no dashboard; the scheduler's HTTP endpoint binds to the loopback address of the
        # scheduler, on 8787 or, when that is taken, any free port (the warning says so)
        warnings.filterwarnings("ignore", message="Port .* is already in use")
        return LocalCluster(**opts)


def _run_dask(payload: list[Any], base_dict: dict[str, Any], source: str, compute: dict[str, Any],
              arrived: Callable[[list[dict[str, Any]]], None], *, workers: int | None, scheduler: str | None,
              client: Any, batch_size: int | None) -> int:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise SweepError(
            "the sweep engine needs dask.distributed: python -m pip install \"mpccert[sweep]\" "
            "(or use engine='serial')."
        ) from None
    own_cluster = None
    own_client = None
    try:
        if client is None:
            if scheduler is not None:
                if not isinstance(scheduler, str) or "://" not in scheduler:
                    raise SweepError(f"scheduler must be an address such as tcp://127.0.0.1:8786; got {scheduler!r}.")
                try:
                    own_client = client = Client(scheduler, timeout="20s")
                except (OSError, TimeoutError) as exc:
                    raise SweepError(f"cannot connect to the Dask scheduler {scheduler!r}: {exc}.") from None
            else:
                own_cluster = local_cluster(workers or (os.cpu_count() or 1))
                own_client = client = Client(own_cluster)
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or (workers or 1))
        size = batch_size or _default_batch_size(len(payload), n_workers, bool(compute.get("closed_loop")))
        # the base travels as its (small) TOML data; each worker parses and pools it once (POOL)
        futures = [
            client.submit(_run_batch, base_dict, source, compute, chunk, pure=False, retries=2)
            for chunk in _batches(payload, size)
        ]
        try:
            for fut in as_completed(futures):
                try:
                    recs = fut.result()
                except Exception as exc:  # the task itself failed (e.g. its workers kept dying)
                    raise SweepEngineError(
                        f"a sweep task failed on the cluster after its retries: {_err(exc)}; "
                        f"finished points are stored, re-run to resume"
                    ) from exc
                arrived(recs)
                fut.release()
        except BaseException:
            for f in futures:
                f.cancel()
            raise
        return n_workers
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()


# ---------------------------------------------------------------- Python API
def sweep(
    base: Any,
    axes: Mapping[str, Any],
    *,
    combine: str = "product",
    compute: Mapping[str, Any] | Compute | None = None,
    disturbance: Mapping[str, Any] | None = None,
    latin: Mapping[str, int] | None = None,
    out: str | Path | None = None,
    **run: Any,
) -> SweepResult:
    """Sweep a scenario over axes; the same engine as ``mpccert sweep``.

    Parameters
    ----------
    base : Scenario or str
        A scenario, a bundled name (``"paper"``) or a scenario file.
    axes : mapping
        ``{key: spec}`` as in a sweep file's ``[axes]`` table, e.g.
        ``{"outer_loop.gamma": {"grid": [0.1, 0.2]}}``; a plain list is a
        grid.
    combine : {"product", "zip"}, optional
    compute : mapping or Compute, optional
        As the ``[compute]`` table; default the certificate only.
    disturbance : mapping, optional
        Fixed ``[disturbance]`` values.
    latin : mapping, optional
        ``{"count": n, "seed": s}`` for ``latin`` axes.
    out : path, optional
        Output directory (database and CSV); without it, nothing is written.
    **run
        ``workers``, ``scheduler``, ``client``, ``engine`` (``"dask"`` or
        ``"serial"``), ``batch_size``, ``resume``, ``progress``: see
        :func:`run_sweep`.

    Returns
    -------
    SweepResult
        ``result.records`` (a list of dicts), ``result.dataframe()`` with
        pandas.

    Examples
    --------
    >>> res = sweep("paper", {"outer_loop.gamma": [0.1, 0.2]}, engine="serial")  # doctest: +SKIP
    >>> [r["hgamma_holds"] for r in res]  # doctest: +SKIP
    [True, False]
    """
    if not isinstance(axes, Mapping):
        raise SweepError(f"axes must be a mapping of scenario key -> spec; got {type(axes).__name__}.")
    ax = {k: ({"grid": list(v)} if isinstance(v, (list, tuple)) else v) for k, v in axes.items()}
    data: dict[str, Any] = {"base": "<api>", "combine": combine, "axes": ax}
    if compute is not None:
        data["compute"] = compute.to_dict() if isinstance(compute, Compute) else dict(compute)
    if disturbance is not None:
        data["disturbance"] = dict(disturbance)
    if latin is not None:
        data["latin"] = dict(latin)
    spec = parse_sweep(data, base=base, source="sweep()")
    return run_sweep(spec, out, **run)
