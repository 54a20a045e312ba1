"""JSON-ready conversion shared by results, bounds and metrics."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ResultNotFoundError

__all__ = ["to_jsonable", "read_json"]


def read_json(path: Path, what: str) -> Any:
    """Parse a JSON file, with one-line errors for a missing or unreadable one.

    Args:
        path: the file.
        what: what it should be, for the message (e.g. ``"bounds file"``).

    Returns:
        The parsed document (any JSON value: the caller checks its type).

    Raises:
        ResultNotFoundError: the file is missing, unreadable or not JSON.
    """
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ResultNotFoundError(f"{what} not found: {path}") from None
    except (OSError, ValueError) as exc:
        raise ResultNotFoundError(f"unreadable {what} {path}: {exc}") from None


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
