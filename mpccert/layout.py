"""The state layout of the 12-state outer-loop model, and conversions.

mpccert stores the outer-loop state in **block order**, the order in which
the paper defines it below eq. (DT system dynamics)::

    x = [p~_x p~_y p~_z | v~_x v~_y v~_z | a_dx a_dy a_dz | eta_x eta_y eta_z]
         0    1    2      3    4    5      6    7    8      9    10    11

The paper's printed weight ``Q = diag(100,1,1,1,100,1,1,1,80,1,1,1)`` is only
meaningful in **per-axis order** ``[p~_x v~_x a_dx eta_x | p~_y ... | p~_z ...]``:
read in block order it would weight p~_x, v~_y and a_dz by 100, 100 and 80 and
leave the y and z position errors almost free, which no tracking design
intends.  Read per axis, it weights the three position errors by 100, 100 and
80 and everything else by 1.  mpccert therefore reads the paper's Q as
per-axis and converts it with :func:`per_axis_to_block`; scenario files say
which layout their Q uses (``Q_layout``), and nothing is guessed.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array
from .errors import DimensionError, InvalidParameterError

__all__ = [
    "STATE_DIM",
    "INPUT_DIM",
    "POSITION",
    "VELOCITY",
    "ACCELERATION",
    "FILTER",
    "Layout",
    "PER_AXIS_TO_BLOCK",
    "per_axis_to_block",
    "block_to_per_axis",
    "to_block",
]

STATE_DIM = 12
"""Dimension of the outer-loop state x = [p~ v~ a_d eta]."""
INPUT_DIM = 3
"""Dimension of the outer-loop input u = s(t_k)."""

POSITION = slice(0, 3)
"""Block-order slice of the position error p~ = p_bar - p."""
VELOCITY = slice(3, 6)
"""Block-order slice of the velocity error v~ = v_bar - v."""
ACCELERATION = slice(6, 9)
"""Block-order slice of the desired acceleration error a_d."""
FILTER = slice(9, 12)
"""Block-order slice of the filter state eta."""

Layout = Literal["block", "per-axis"]

# PER_AXIS_TO_BLOCK[i] is the per-axis index of block index i:
# block index 4*0+q... block (quantity q, axis a) = 3q + a ; per-axis = 4a + q.
PER_AXIS_TO_BLOCK: npt.NDArray[np.intp] = np.array(
    [4 * axis + quantity for quantity in range(4) for axis in range(3)], dtype=np.intp
)
"""Permutation ``perm`` with ``x_block = x_per_axis[perm]``."""
PER_AXIS_TO_BLOCK.setflags(write=False)
_BLOCK_TO_PER_AXIS = np.argsort(PER_AXIS_TO_BLOCK)


def _permute(name: str, value: Any, perm: npt.NDArray[np.intp]) -> npt.NDArray[np.float64]:
    arr = as_float_array(name, value)
    if arr.shape == (STATE_DIM,):
        return arr[perm]
    if arr.shape == (STATE_DIM, STATE_DIM):
        return arr[np.ix_(perm, perm)]
    if arr.ndim == 2 and arr.shape[1] == STATE_DIM:
        return arr[:, perm]
    raise DimensionError(
        f"{name}: expected a state (12,), a weight (12, 12) or a trajectory (n, 12) "
        f"but found shape {arr.shape}."
    )


def per_axis_to_block(value: Any) -> npt.NDArray[np.float64]:
    """Convert a state, trajectory or weight from per-axis to block order.

    Parameters
    ----------
    value : (12,) or (12, 12) or (n, 12) array_like
        A state vector, a weight matrix, or a trajectory (one state per row)
        in per-axis order ``[p~_x v~_x a_dx eta_x p~_y ...]``.

    Returns
    -------
    (12,) or (12, 12) or (n, 12) ndarray
        The same object in block order ``[p~ v~ a_d eta]``.

    Examples
    --------
    >>> import numpy as np
    >>> Q = per_axis_to_block(np.diag([100, 1, 1, 1, 100, 1, 1, 1, 80, 1, 1, 1]))
    >>> np.diag(Q)[:3]
    array([100., 100.,  80.])
    """
    return _permute("value", value, PER_AXIS_TO_BLOCK)


def block_to_per_axis(value: Any) -> npt.NDArray[np.float64]:
    """Convert a state, trajectory or weight from block to per-axis order.

    The inverse of :func:`per_axis_to_block`; same shapes.
    """
    return _permute("value", value, _BLOCK_TO_PER_AXIS)


def to_block(value: Any, layout: str) -> npt.NDArray[np.float64]:
    """Return ``value`` in block order, given the layout it is written in.

    Parameters
    ----------
    value : (12,) or (12, 12) or (n, 12) array_like
    layout : {"block", "per-axis"}
        The layout ``value`` is written in.  There is no default: the caller
        states it.
    """
    if layout == "block":
        return _permute("value", value, np.arange(STATE_DIM))
    if layout == "per-axis":
        return per_axis_to_block(value)
    raise InvalidParameterError(
        f"layout must be 'block' or 'per-axis'; got {layout!r}."
    )
