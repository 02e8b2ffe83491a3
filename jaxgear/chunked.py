"""Long independent sweeps in chunks: progress, a store of finished chunks, and resumption after a kill.

A map of (parameter values x speeds) is cut into chunks of whole rows of the parameter axis
(or of speeds when there is no parameter). Each chunk is one call of the sweep engine and, once
finished, one netCDF file in the store `<out>.parts/` (written to a temporary name and renamed,
so a file in the store is always complete). A manifest records the settings; `resume` skips
the chunks already stored and refuses a store made with other settings. At the end the chunks
are concatenated into `out` (and the store removed). Killing the process at any moment loses at
most the chunk in flight, and because a chunk is the same computation whether run before or
after an interruption, the resumed result equals the uninterrupted one exactly.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np
import xarray as xr

from jaxgear.params import ParameterError

__all__ = ["run_chunked"]


def _digest(settings: dict) -> str:
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]


def run_chunked(run: Callable[[np.ndarray], xr.Dataset], axis: str, values: np.ndarray, points_per_unit: int,
                chunk: int, out: Path, settings: dict, *, resume: bool = False,
                progress: Callable[[str], None] | None = None) -> xr.Dataset:
    """Run `run(values[i:j])` chunk by chunk along dimension `axis`, storing each; return the merged Dataset.

    `points_per_unit` is the number of points one value of the axis stands for (for the rate and ETA).
    """
    from jaxgear import io

    if chunk < 1:
        raise ParameterError(f"--chunk {chunk} is not allowed: must be >= 1 values of the chunked axis")
    out = Path(out)
    store = out.with_name(out.name + ".parts")
    manifest = store / "manifest.json"
    key = _digest(dict(settings, axis=axis, values=np.asarray(values).tolist(), chunk=chunk))
    if store.exists():
        if not resume:
            raise ParameterError(f"{store} holds an interrupted run: add --resume to continue it, or delete it")
        try:
            stored = json.loads(manifest.read_text())["key"]
        except (OSError, ValueError, KeyError):
            raise ParameterError(f"{store} has no readable manifest: delete it to start again") from None
        if stored != key:
            raise ParameterError(f"{store} was made with other settings: delete it or choose another --out")
    else:
        store.mkdir(parents=True)
        manifest.write_text(json.dumps(dict(key=key, settings=settings), default=str))
    starts = list(range(0, len(values), chunk))
    say = progress or (lambda text: print(text, file=sys.stderr, flush=True))
    done_points, t0 = 0, time.perf_counter()
    total = len(values) * points_per_unit
    for n, i in enumerate(starts):
        part = store / f"part_{n:05d}.nc"
        if part.exists():
            say(f"[chunk {n + 1}/{len(starts)}] already stored")
            continue
        ds = run(values[i:i + chunk])
        io.write_netcdf(ds, part)
        done_points += len(values[i:i + chunk]) * points_per_unit
        remaining = total - sum(len(values[j:j + chunk]) for j in starts[: n + 1]) * points_per_unit
        rate = done_points / (time.perf_counter() - t0)
        say(f"[chunk {n + 1}/{len(starts)}] {total - remaining}/{total} points, {rate:.1f} points/s, "
            f"ETA {remaining / rate:.0f} s")
    parts = []
    for n in range(len(starts)):
        with xr.open_dataset(store / f"part_{n:05d}.nc", engine="scipy") as ds:
            parts.append(ds.load())
    merged = xr.concat(parts, dim=axis, data_vars="minimal", coords="minimal", compat="override",
                       combine_attrs="override")
    merged.attrs["elapsed_s"] = float(sum(p.attrs.get("elapsed_s", 0.0) for p in parts))
    merged.attrs["n_points"] = int(sum(int(p.attrs.get("n_points", 0)) for p in parts))
    merged.attrs["n_failed"] = int(sum(int(p.attrs.get("n_failed", 0)) for p in parts))
    merged.attrs["chunks"] = len(starts)
    io.write_netcdf(merged, out)
    shutil.rmtree(store)
    return merged
