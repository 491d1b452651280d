"""Argument checks shared by the configuration dataclasses: each raises :class:`~mrctrl.errors.InputError`
(a ``ValueError``) whose message names the parameter and the value it got."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import InputError


def finite(name: str, value: Any) -> float:
    """``value`` as a finite float, else InputError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise InputError(f"{name} must be finite, got {value!r}")
    return v


def positive(name: str, value: Any, allow_zero: bool = False) -> float:
    """``value`` as a finite float > 0 (>= 0 with ``allow_zero``)."""
    v = finite(name, value)
    if v < 0 or (v == 0 and not allow_zero):
        raise InputError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


def vector3(name: str, value: Any) -> tuple[float, float, float]:
    """``value`` as three finite floats."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be 3 numbers, got {value!r}") from exc
    if arr.size != 3:
        raise InputError(f"{name} must have 3 components, got {arr.size} ({value!r})")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {value!r}")
    return float(arr[0]), float(arr[1]), float(arr[2])


def axis_triple(name: str, value: Any, allow_zero: bool = False) -> tuple[float, float, float]:
    """A per-axis parameter: one number (used for all three axes) or three, finite and > 0 (>= 0 with
    ``allow_zero``)."""
    bound = ">= 0" if allow_zero else "> 0"
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be 1 or 3 finite numbers {bound}, got {value!r}") from exc
    if arr.size == 1:
        arr = np.repeat(arr, 3)
    bad = np.any(arr < 0) if allow_zero else np.any(arr <= 0)
    if arr.size != 3 or not np.all(np.isfinite(arr)) or bad:
        raise InputError(f"{name} must be 1 or 3 finite numbers {bound}, got {value!r}")
    return float(arr[0]), float(arr[1]), float(arr[2])
