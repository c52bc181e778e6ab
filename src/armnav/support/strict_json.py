"""Strict JSON for every file armnav writes: no NaN or Infinity (which JSON does not have).

A missing or undefined number (NaN, +-inf: e.g. a peak speed of a run that never moved) is
written as ``null``; :func:`dumps` then refuses anything non-finite that is left
(``allow_nan=False``), so a file that a strict parser rejects is never written.
"""

from __future__ import annotations

import json
import math

import numpy as np


def finite_or_none(obj):
    """obj with every non-finite float (Python or NumPy) replaced by None; NumPy scalars and
    arrays as Python numbers and lists, tuples as lists. Recursive over dicts and lists."""
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return finite_or_none(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def dumps(obj, **kwargs) -> str:
    """json.dumps of :func:`finite_or_none` (obj), strict (``allow_nan=False``)."""
    return json.dumps(finite_or_none(obj), allow_nan=False, **kwargs)
