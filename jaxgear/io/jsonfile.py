"""Results to JSON files: plain data (NaN and inf as null), with their provenance, written atomically."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from jaxgear.io.files import write_atomic
from jaxgear.io.provenance import attributes

__all__ = ["plain", "write_json"]


def plain(x):
    """`x` as JSON-safe data: NumPy scalars to Python, non-finite floats to None, tuples to lists."""
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_json(data, path: str | Path) -> Path:
    """Write `plain(data)` to `path` through `files.write_atomic`; process 0 only in a distributed run.

    A result (a dict) also gets a `provenance` entry: the jaxgear version, the command line and the
    time, as a netCDF result's attributes (`provenance.attributes`)."""
    if isinstance(data, dict) and "provenance" not in data:
        data = dict(data, provenance=attributes())
    text = json.dumps(plain(data), indent=2, allow_nan=False) + "\n"
    return write_atomic(path, lambda tmp: tmp.write_text(text))
