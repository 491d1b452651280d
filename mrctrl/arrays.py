"""One array vocabulary for formulas written once and evaluated on numpy arrays or on CasADi symbols.

The reference trajectories (:mod:`mrctrl.references`), the flatness relations (:mod:`mrctrl.flatness`) and
the body-rate conversion (:mod:`mrctrl.conventions`) are written against :func:`namespace`, so that the same
source gives the numeric values every controller uses and the symbolic expressions that the compiled NMPC
step (:mod:`controllers.mpc.step`) builds into C. A signal sampled at M times is an (M, k) array: a numpy
array, or a CasADi SX/MX matrix with M rows; a column is ``col(a, i)`` ((M,) in numpy, (M, 1) in CasADi).

Only elementwise operations, column stacking and row slicing are used, so both backends give the same
numbers up to rounding (no reductions whose order could differ).
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np


def is_symbolic(*xs: Any) -> bool:
    """Whether any argument is a CasADi SX or MX expression."""
    return any(isinstance(x, (ca.SX, ca.MX)) for x in xs)


def _np_where(cond: Any, a: Any, b: Any) -> np.ndarray:
    return np.where(cond, a, b)


def _np_columns(*cols: Any) -> np.ndarray:
    return np.column_stack(cols)


def _np_col(a: Any, i: int) -> np.ndarray:
    return a[:, i]


def _np_zeros_like(a: Any) -> np.ndarray:
    return np.zeros_like(np.asarray(a, dtype=float))


def _ca_where(cond: Any, a: Any, b: Any) -> Any:
    shape = cond.shape
    return ca.if_else(cond, a * ca.DM.ones(*shape) if not is_symbolic(a) else a,
                      b * ca.DM.ones(*shape) if not is_symbolic(b) else b)


def _ca_columns(*cols: Any) -> Any:
    rows = max((c.shape[0] for c in cols if hasattr(c, "shape") and len(c.shape) == 2), default=1)
    return ca.horzcat(*[c if hasattr(c, "shape") and len(c.shape) == 2 and c.shape[0] == rows
                        else c * ca.DM.ones(rows, 1) for c in cols])


def _ca_col(a: Any, i: int) -> Any:
    return a[:, i]


def _ca_zeros_like(a: Any) -> Any:
    return (ca.MX if isinstance(a, ca.MX) else ca.SX).zeros(*a.shape)


NUMPY = SimpleNamespace(
    symbolic=False, sin=np.sin, cos=np.cos, tan=np.tan, asin=np.arcsin, atan2=np.arctan2, sqrt=np.sqrt, hypot=np.hypot,
    fmax=np.maximum, fmin=np.minimum, floor=np.floor, where=_np_where, columns=_np_columns, col=_np_col,
    zeros_like=_np_zeros_like, vstack=np.vstack,
)
"""The numpy namespace."""

CASADI = SimpleNamespace(
    symbolic=True, sin=ca.sin, cos=ca.cos, tan=ca.tan, asin=ca.asin, atan2=ca.atan2, sqrt=ca.sqrt, hypot=ca.hypot,
    fmax=ca.fmax, fmin=ca.fmin, floor=ca.floor, where=_ca_where, columns=_ca_columns, col=_ca_col,
    zeros_like=_ca_zeros_like, vstack=lambda rows: ca.vertcat(*rows),
)
"""The CasADi namespace (SX or MX matrices)."""


def namespace(*xs: Any) -> SimpleNamespace:
    """:data:`CASADI` if any argument is symbolic, else :data:`NUMPY`."""
    return CASADI if is_symbolic(*xs) else NUMPY


def clip(xp: SimpleNamespace, x: Any, lo: Any, hi: Any) -> Any:
    """``min(max(x, lo), hi)`` elementwise (numpy's ``clip``)."""
    return xp.fmin(xp.fmax(x, lo), hi)


def gradient_rows(xp: SimpleNamespace, a: Any, h: float) -> Any:
    """numpy's ``np.gradient(a, h, axis=0)`` for an (M, k) array with M >= 2: one-sided differences at the
    ends, central ones inside."""
    m = a.shape[0]
    first = (a[1:2, :] - a[0:1, :]) / h
    last = (a[m - 1:m, :] - a[m - 2:m - 1, :]) / h
    if m == 2:
        return xp.vstack([first, last])
    inner = (a[2:m, :] - a[0:m - 2, :]) / (2.0 * h)
    return xp.vstack([first, inner, last])
