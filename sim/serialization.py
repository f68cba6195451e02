"""Plain data for JSON: numpy arrays and scalars become lists and Python numbers, NaN and inf become None."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["plain_data"]


def plain_data(obj):
    """``obj`` as plain JSON data (dicts, lists, str, int, float, bool, None).

    numpy arrays become (nested) lists, numpy scalars Python numbers, tuples
    lists, and non-finite floats None, so ``json.dumps(..., allow_nan=False)``
    always succeeds and the file is standard JSON.
    """
    if isinstance(obj, dict):
        return {str(k): plain_data(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain_data(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain_data(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"not JSON data: {type(obj).__name__}")
