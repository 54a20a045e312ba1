"""JSON-ready conversion shared by results, bounds and metrics."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["to_jsonable"]


def to_jsonable(x: Any) -> Any:
    """Convert numpy scalars and arrays, tuples and dict keys to plain JSON types.

    Non-finite floats become None (JSON has no nan or inf).

    Args:
        x: any nesting of dicts, lists, tuples, numpy arrays and scalars.

    Returns:
        The same structure with plain Python types.
    """
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x
