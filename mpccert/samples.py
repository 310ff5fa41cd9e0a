r"""Sampled logs: reading them, fitting the spline, and how well it fits.

A logged flight becomes a reference through
:meth:`mpccert.trajectories.PolynomialReference.from_samples`; what that needs lives here:
:func:`read_samples` reads the CSV file (columns ``t,x,y,z[,yaw]``, capped by
:data:`MAX_SAMPLES` rows and :data:`MAX_SAMPLE_FILE_BYTES` bytes), :func:`_spline_segments`
fits the interpolating spline of degree >= 5 (scipy) and cuts it into polynomial segments, and
:class:`SampleFit` records the fit: the residual at the samples and the resolution check (the
spline through every other sample against the full one).  Every name here stays importable from
:mod:`mpccert.trajectories`.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ._validation import as_scalar
from .errors import InvalidParameterError

__all__ = ["SampleFit", "read_samples", "MAX_SAMPLES", "MAX_SAMPLE_FILE_BYTES"]

FloatArray = npt.NDArray[np.float64]

MAX_SAMPLES = 200_000
"""Cap on the rows of a sample file (an hour logged at 50 Hz: 180 000)."""
MAX_SAMPLE_FILE_BYTES = 20_000_000
"""Cap on the size of a sample file [bytes]."""


@dataclass(frozen=True)
class SampleFit:
    """How a spline fits a sampled log (:meth:`~mpccert.trajectories.PolynomialReference.from_samples`).

    Attributes
    ----------
    samples : int
        Rows used.
    degree : int
        Spline degree.
    span : float
        Logged time span [s] (the reference starts at 0).
    time_offset : float
        The log time of the first sample [s], subtracted from every time.
    max_residual : float
        Largest ``|spline - sample|`` in position at the samples [m].
    half_position_difference, half_acceleration_difference : float
        Largest difference, in position [m] and acceleration [m/s²], between the spline through every
        other sample and the full one: an estimate of what the log does not resolve.
    sparse : bool
        ``half_acceleration_difference > sparse_tol * g``: the samples are too sparse for the requested
        smoothness (shown by :func:`mpccert.scenario.reference_note`).
    sparse_tol : float
        The threshold used, as a fraction of ``g``.
    """

    samples: int
    degree: int
    span: float
    time_offset: float
    max_residual: float
    half_position_difference: float
    half_acceleration_difference: float
    sparse: bool
    sparse_tol: float



def _spline_segments(
    t: npt.ArrayLike,
    position: npt.ArrayLike,
    yaw: npt.ArrayLike | None,
    degree: int,
    g: float,
    sparse_tol: float,
) -> tuple[FloatArray, FloatArray, FloatArray, float, SampleFit]:
    """The interpolating spline through a log, as segments: the body of
    :meth:`~mpccert.trajectories.PolynomialReference.from_samples` (see there for the parameters,
    the checks and the errors).

    Returns
    -------
    durations : (m,) ndarray
    coefficients : (m, 3, degree+1) ndarray
    yaw_coefficients : (m, degree+1) ndarray
    g : float
        The checked gravitational acceleration.
    fit : SampleFit
    """
    from scipy.interpolate import make_interp_spline

    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or not 5 <= int(degree) <= 9:
        raise InvalidParameterError(
            f"degree must be an integer from 5 to 9 (the snap needs a C4 spline, degree >= 5); got {degree!r}."
        )
    k = int(degree)
    ts = np.array(t, dtype=np.float64)
    P = np.array(position, dtype=np.float64)
    if ts.ndim != 1 or P.shape != (ts.size, 3):
        raise InvalidParameterError(
            f"the samples must be n times and an (n, 3) position array; got shapes {ts.shape} and {P.shape}."
        )
    n = ts.size
    if n > MAX_SAMPLES:
        raise InvalidParameterError(f"{n} samples is above the cap of {MAX_SAMPLES}; decimate the log.")
    if n < 2 * k + 2:
        raise InvalidParameterError(
            f"{n} samples are too few for a spline of degree {k}: give at least {2 * k + 2} "
            f"(2 * degree + 2, so that the spline through every other sample, the resolution check, "
            f"exists too)."
        )
    Y = np.zeros(n) if yaw is None else np.array(yaw, dtype=np.float64)
    if Y.shape != (n,):
        raise InvalidParameterError(f"yaw must have one value per sample ({n}); got shape {Y.shape}.")
    for name, arr in (("t", ts), ("position", P), ("yaw", Y)):
        bad = ~np.isfinite(arr)
        if np.any(bad):
            row = int(np.argwhere(bad)[0][0])
            raise InvalidParameterError(
                f"sample {row} (row {row + 1} of the data) has a non-finite {name}: "
                f"{arr[row].tolist()}. Remove or repair that row."
            )
    steps = np.diff(ts)
    if np.any(steps <= 0):
        row = int(np.argmax(steps <= 0)) + 1
        raise InvalidParameterError(
            f"the sample times must be strictly increasing: sample {row} (t = {ts[row]!r}) follows "
            f"t = {ts[row - 1]!r}. Sort the log and remove duplicate times."
        )
    ts0 = ts - ts[0]
    Y = np.unwrap(Y)
    data = np.column_stack([P, Y])
    spline = make_interp_spline(ts0, data, k=k)
    # the spline's pieces, in ascending powers of tau = t - t_i: the Taylor coefficients at each
    # breakpoint (a B-spline evaluates the piece to the right of a knot there)
    breaks = np.unique(spline.t[(spline.t >= ts0[0]) & (spline.t <= ts0[-1])])
    durations = np.diff(breaks)
    left = breaks[:-1]
    asc = np.stack([spline(left, nu=j) / math.factorial(j) for j in range(k + 1)], axis=-1)  # (m, 4, k+1)
    coeffs = asc[:, :3, :]
    ycoeffs = asc[:, 3, :]
    # the fit: residual at the samples, and the resolution check (every other sample)
    resid = float(np.max(np.abs(spline(ts0)[:, :3] - P)))
    half = make_interp_spline(ts0[::2], data[::2], k=k)
    grid = ts0[(ts0 >= ts0[::2][0]) & (ts0 <= ts0[::2][-1])]
    pos_diff = float(np.max(np.linalg.norm(half(grid)[:, :3] - spline(grid)[:, :3], axis=1)))
    acc_diff = float(np.max(np.linalg.norm(half(grid, 2)[:, :3] - spline(grid, 2)[:, :3], axis=1)))
    g_value = as_scalar("g", g, positive=True)
    sparse = acc_diff > sparse_tol * g_value
    fit = SampleFit(
        samples=n, degree=k, span=float(ts0[-1]), time_offset=float(ts[0]), max_residual=resid,
        half_position_difference=pos_diff, half_acceleration_difference=acc_diff, sparse=bool(sparse),
        sparse_tol=float(sparse_tol),
    )
    return durations, coeffs, ycoeffs, g_value, fit


def read_samples(path: str | Path) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Read a sample log: a CSV file with columns ``t,x,y,z[,yaw]`` (a header line is optional).

    Parameters
    ----------
    path : str or Path
        A regular file of at most :data:`MAX_SAMPLE_FILE_BYTES` bytes and :data:`MAX_SAMPLES` rows.
        Blank lines and lines starting with ``#`` are skipped.

    Returns
    -------
    t : (n,) ndarray
    position : (n, 3) ndarray
    yaw : (n,) ndarray or None

    Raises
    ------
    InvalidParameterError
        The file does not exist, is not a regular file, is too large, or a row has the wrong number
        of columns, a non-number or a NaN (the message names the line).
    """
    p = Path(path)
    if not p.exists():
        raise InvalidParameterError(f"the sample file {str(p)!r} does not exist. Check the path (relative to the scenario file).")
    if not p.is_file():
        raise InvalidParameterError(f"the sample file {str(p)!r} is not a regular file.")
    size = p.stat().st_size
    if size > MAX_SAMPLE_FILE_BYTES:
        raise InvalidParameterError(
            f"the sample file {str(p)!r} has {size} bytes, above the cap of {MAX_SAMPLE_FILE_BYTES}; decimate the log."
        )
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidParameterError(f"cannot read the sample file {str(p)!r}: {exc}.") from exc
    rows: list[list[float]] = []
    ncols = None
    header_seen = False
    for lineno, parts in enumerate(csv.reader(text.splitlines()), start=1):
        if not parts or not "".join(parts).strip() or parts[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in parts]
        if not rows and not header_seen and cells[0].lower() == "t":
            expected = (["t", "x", "y", "z"], ["t", "x", "y", "z", "yaw"])
            if [c.lower() for c in cells] not in expected:
                raise InvalidParameterError(
                    f"{p.name}, line {lineno}: the header must be t,x,y,z or t,x,y,z,yaw; got {','.join(cells)}."
                )
            header_seen = True
            continue
        if len(cells) not in (4, 5) or (ncols is not None and len(cells) != ncols):
            raise InvalidParameterError(
                f"{p.name}, line {lineno}: expected {ncols or '4 or 5'} columns (t,x,y,z[,yaw]); got {len(cells)}."
            )
        ncols = len(cells)
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise InvalidParameterError(f"{p.name}, line {lineno}: not a number in {','.join(cells)}.") from None
        if not all(math.isfinite(v) for v in vals):
            raise InvalidParameterError(
                f"{p.name}, line {lineno}: NaN or infinite value in {','.join(cells)}. Remove or repair the row."
            )
        rows.append(vals)
        if len(rows) > MAX_SAMPLES:
            raise InvalidParameterError(f"{p.name}: more than {MAX_SAMPLES} rows (the cap); decimate the log.")
    if not rows:
        raise InvalidParameterError(f"the sample file {str(p)!r} has no data rows.")
    arr = np.array(rows)
    return arr[:, 0], arr[:, 1:4], (arr[:, 4] if arr.shape[1] == 5 else None)
