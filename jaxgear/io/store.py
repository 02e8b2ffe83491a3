"""Long independent sweeps in chunks: a zarr store written region by region, verified, resumable after a kill.

A map of (parameter values x speeds) is cut into chunks of whole rows of the parameter axis
(or of speeds when there is no parameter). Each chunk is one call of the sweep engine. The
store `<out>.zarr` is a zarr (format 2) group laid out as the whole map: every variable along
the chunked axis has zarr chunks of exactly one map chunk, so a map chunk is written as one
region (`xarray.Dataset.to_zarr(region=...)`) into files of its own, and the store is readable
with `xarray.open_zarr` at any time. The store's own metadata (its group attributes, key
`jaxgear_store`) hold the run's settings and, per finished chunk, the SHA-256 of its region
as read back after writing, its axis values being part of what is hashed; zarr writes each
metadata and chunk file atomically (a temporary file, then rename), and the record of a chunk
is written only after its region, so a kill at any moment leaves at most the chunk in flight
unrecorded.

`resume` verifies every recorded chunk (its region reads, its axis values are the chunk's,
its checksum matches) and recomputes the ones that fail, saying why; a store made with other
settings, or by another version of jaxgear, or that is not a jaxgear store, is refused in one
line and left as it is. A lock (`<out>.zarr.lock`) keeps two runs out of one store. At the end
the store is read whole, written to `out` (netCDF-4), read back and checked (its axis holds
every value, in order) before the store is removed. Because a chunk is the same computation
whether run before or after an interruption, the resumed result equals the uninterrupted one
bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import warnings
from pathlib import Path
from typing import Callable

import numpy as np
import xarray as xr

from jaxgear.io.files import OutputError, lock
from jaxgear.io.netcdf import read_netcdf, write_netcdf
from jaxgear.params import ParameterError
from jaxgear.placement import devices
from jaxgear.progress import Progress

__all__ = ["run_chunked", "store_path", "in_progress", "STORE_FORMAT"]

STORE_FORMAT = 4  # 4: a zarr store with its attributes recorded; 3 recorded no attributes; 2 was a folder of netCDF parts with a JSON manifest (`<out>.parts`)
RECORD = "jaxgear_store"  # the group attribute holding the run's settings and the finished chunks
TEXT_WIDTH = 64  # characters kept of a text variable (regime names, status): a longer one is refused, never cut
_ZARR = dict(zarr_format=2, consolidated=False)

_open_stores: set[Path] = set()


def store_path(out: Path) -> Path:
    """The store of the map written to `out`."""
    out = Path(out)
    return out.with_name(out.name + ".zarr")


def in_progress() -> list[Path]:
    """The stores this process is filling now and that hold a chunk (for the note printed on Ctrl-C)."""
    return sorted(p for p in _open_stores if p.is_dir())


def _digest(settings: dict) -> str:
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]


def run_chunked(run: Callable[[np.ndarray], xr.Dataset], axis: str, values: np.ndarray, points_per_unit: int,
                chunk: int, out: Path, settings: dict, *, resume: bool = False,
                notes: Callable[[str], None] | None = None, progress: bool = False) -> xr.Dataset:
    """Run `run(values[i:j])` chunk by chunk along dimension `axis`, storing each; return the merged Dataset.

    `points_per_unit` is the number of points one value of the axis stands for (for the rate and
    ETA of the progress bar, `progress`); `notes` receives what is said about the store (a chunk
    found damaged), stderr by default.
    """
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise ParameterError(f"--chunk {chunk} is not allowed: must be >= 1 values of the chunked axis")
    out = Path(out)
    store = store_path(out)
    values = np.asarray(values)
    starts = list(range(0, len(values), chunk))
    pieces = [values[i:i + chunk] for i in starts]
    key = _digest(dict(settings, axis=axis, values=values.tolist(), chunk=chunk))
    leader = devices.is_leader()
    say = (notes or (lambda text: print(text, file=sys.stderr, flush=True))) if leader else (lambda text: None)
    with lock([store] if leader else []):
        refused, kept, record = None, [False] * len(starts), None
        if leader:  # process 0 owns the store; in a distributed run the others learn what to run from it
            try:
                _refuse_old_store(out, resume)
                record = _open_store(store, key, resume)
                if record is not None:
                    kept = _verified(store, record, axis, pieces, say)
            except ParameterError as e:
                refused = e
        plan = devices.agree(np.array([refused is not None] + kept))
        if plan[0]:
            raise refused or ParameterError(f"process 0 refused the run of {out} (its error says why)")
        todo = [n for n in range(len(starts)) if not plan[1 + n]]
        if leader:
            _open_stores.add(store)
        try:
            with Progress(out.name, len(values) * points_per_unit, enabled=progress and leader) as bar:
                bar.skip(sum(len(pieces[n]) for n in range(len(starts)) if plan[1 + n]) * points_per_unit)
                for n in todo:
                    ds = run(pieces[n])
                    if leader:
                        try:
                            if record is None:
                                record = _create(store, ds, axis, values, chunk, key, settings)
                            _write_chunk(store, record, ds, axis, n, starts[n], pieces[n])
                        except OSError as err:
                            raise OutputError(f"could not write chunk {n + 1} into {store}: "
                                              f"{err.strerror or err} (the chunks recorded before it are kept)") \
                                from None
                    bar.advance(len(pieces[n]) * points_per_unit, f"chunk {n + 1}/{len(starts)}")
        finally:
            _open_stores.discard(store)
        if not leader:
            return None
        merged = _merge(store, record, axis, len(starts))
        write_netcdf(merged, out)
        _check_merged(out, axis, values, merged, store)
        try:
            shutil.rmtree(store)
        except OSError as err:  # the result is written and verified: a store left behind is only clutter
            say(f"warning: wrote {out}, but could not remove its store {store}: {err.strerror or err}; remove it "
                "by hand")
    return merged


def _refuse_old_store(out: Path, resume: bool) -> None:
    old = out.with_name(out.name + ".parts")
    if resume and old.exists() and not store_path(out).exists():
        raise ParameterError(f"{old} was written by another version of jaxgear (a folder of netCDF parts): finish it "
                             "with that version, or delete it to start again")


def _read_record(store: Path) -> dict:
    """The store's record (its group attribute), or a one-line refusal saying what is wrong with it."""
    import zarr

    try:
        attrs = dict(zarr.open_group(str(store), mode="r", zarr_format=2).attrs)
    except Exception:  # not a zarr group, unreadable metadata: zarr raises many kinds
        raise ParameterError(f"{store} has no readable zarr metadata: delete it to start again") from None
    record = attrs.get(RECORD)
    if not isinstance(record, dict) or "key" not in record:
        raise ParameterError(f"{store} is not a jaxgear map store: delete it (or choose another --out) to start again")
    return record


def _open_store(store: Path, key: str, resume: bool) -> dict | None:
    """The record of the store there, checked to belong to this run (refused otherwise); None when there is none."""
    if not (store.exists() or store.is_symlink()):
        return None  # (a half-laid-out store of a killed run was removed with the lock: `files.lock`)
    if store.is_symlink():
        raise ParameterError(f"{store} is a link: the map's store must be a folder of its own (move it there)")
    if not store.is_dir():
        raise ParameterError(f"{store} is in the way of the map's store: it is not a folder")
    if not resume:
        raise ParameterError(f"{store} holds an interrupted run: add --resume to continue it, or delete it")
    record = _read_record(store)
    if record["key"] != key:
        raise ParameterError(f"{store} was made with other settings (the values, --chunk, the model, its parameters "
                             "or the sweep's options differ): delete it or choose another --out")
    if record.get("format") != STORE_FORMAT or not isinstance(record.get("chunks"), dict) or \
            not isinstance(record.get("layout"), dict) or not isinstance(record.get("attributes"), dict):
        raise ParameterError(f"{store} was written by another version of jaxgear (another store format): delete it "
                             "to start again")
    changed = _layout_changes(store, record)
    if changed:
        raise ParameterError(f"{store}: {changed}, not as the store was laid out: delete it to start again")
    if not all(os.access(p, os.W_OK) for p in [store, *(q for q in store.rglob("*") if q.is_dir())]):
        raise ParameterError(f"{store} is not writable: make it writable to resume, or delete it")
    return record


def _layout(store: Path) -> dict:
    """Each array's zarr metadata: dtype, shape, chunks, fill value, dimensions."""
    import zarr

    group = zarr.open_group(str(store), mode="r", zarr_format=2)
    layout = {}
    with warnings.catch_warnings():  # a damaged member is reported by the comparison, in one line
        warnings.simplefilter("ignore")
        arrays = list(group.arrays())
    for name, array in arrays:
        meta = array.metadata.to_dict()
        layout[name] = dict(dtype=str(meta.get("dtype")), shape=list(array.shape), chunks=list(array.chunks),
                            fill_value=str(meta.get("fill_value")),
                            dims=list(array.attrs.get("_ARRAY_DIMENSIONS", [])))
    return layout


def _attributes(store: Path) -> dict:
    """Every attribute the merged result will carry, as stored: the group's (less the run's record) under "",
    and each array's (units, long names, the settings copied as attributes) under its name."""
    import zarr

    group = zarr.open_group(str(store), mode="r", zarr_format=2)
    attributes = {"": {k: v for k, v in group.attrs.items() if k != RECORD}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arrays = list(group.arrays())
    for name, array in arrays:
        attributes[name] = dict(array.attrs)
    return json.loads(json.dumps(attributes, sort_keys=True, default=str))  # as JSON reads them back


def _printable(name: str) -> str:
    """A name as written, or quoted where it holds what would break a one-line message (a newline)."""
    return name if name.isprintable() else repr(name)


def _attribute_changes(store: Path, record: dict) -> str | None:
    """Which attribute differs from the one the store was laid out with (None: none), named."""
    try:
        now = _attributes(store)
    except Exception as err:  # unreadable metadata: zarr raises many kinds
        return f"its attributes cannot be read ({type(err).__name__})"
    laid = record.get("attributes")
    if not isinstance(laid, dict):
        return "its record of the attributes is missing"
    for owner in sorted(set(laid) | set(now)):
        a, b = laid.get(owner, {}), now.get(owner, {})
        where = "the store's" if owner == "" else f"{_printable(owner)}'s"
        for key in sorted(set(a) | set(b)):
            name = _printable(key)
            if key not in b:
                return f"{where} attribute {name} was removed"
            if key not in a:
                return f"{where} attribute {name} was added"
            if json.dumps(a[key], sort_keys=True) != json.dumps(b[key], sort_keys=True):
                return f"{where} attribute {name} is {str(b[key])[:40]!r} (laid out as {str(a[key])[:40]!r})"
    return None


def _fixed_digest(ds: xr.Dataset, axis: str) -> str:
    """SHA-256 of the variables that do not lie along the chunked axis (a sweep's speeds, its sample index)."""
    h = hashlib.sha256()
    for name in sorted(str(k) for k in ds.variables):
        if axis in ds[name].dims:
            continue
        data = np.asarray(ds[name].values)
        h.update(name.encode() + str(data.shape).encode() + str(data.dtype).encode())
        h.update(np.ascontiguousarray(data).tobytes() if data.dtype.kind != "O" else repr(data.tolist()).encode())
    return h.hexdigest()


def _layout_changes(store: Path, record: dict) -> str | None:
    """What of the store's layout differs from the one recorded when it was laid out (None: nothing)."""
    try:
        now = _layout(store)
    except Exception as err:  # unreadable array metadata: zarr raises many kinds
        return f"its arrays cannot be read ({type(err).__name__})"
    for name, laid in record["layout"].items():
        if name not in now:
            return f"the array {name} is missing"
        for key, value in laid.items():
            if now[name].get(key) != value:
                return f"the {key} of {name} is {now[name].get(key)} (laid out as {value})"
    extra = sorted(set(now) - set(record["layout"]))
    if extra:
        return f"it holds an array {extra[0]} it was not laid out with"
    changed = _attribute_changes(store, record)
    if changed:
        return changed
    try:
        with _open(store) as ds:
            fixed = _fixed_digest(ds, record["axis"])
    except Exception as err:
        return f"its variables cannot be opened ({type(err).__name__})"
    if fixed != record.get("fixed_sha256"):
        return "the values of its variables not along the chunked axis (speeds, sample index) were changed"
    return None


def _text(var: xr.DataArray) -> bool:
    return var.dtype.kind in "UO"


def _create(store: Path, ds: xr.Dataset, axis: str, values: np.ndarray, chunk: int, key: str, settings: dict) -> dict:
    """Lay out the whole map's store from its first computed chunk (metadata only: no chunk is written), atomically.

    Every variable along `axis` gets the map's full length and zarr chunks of one map chunk
    along it (whole along its other dimensions); the others are written as they are.
    """
    import dask.array as da

    template = xr.Dataset(attrs=dict(ds.attrs))
    encoding = {}
    for name, var in ds.variables.items():
        if axis not in var.dims:
            template[name] = var.copy()
            continue
        shape = tuple(len(values) if d == axis else var.sizes[d] for d in var.dims)
        chunks = tuple(chunk if d == axis else var.sizes[d] for d in var.dims)
        dtype = np.dtype(f"<U{TEXT_WIDTH}") if _text(var) else var.dtype
        if name == axis:
            template = template.assign_coords({axis: (axis, values.astype(var.dtype), dict(var.attrs))})
        else:
            template[name] = (var.dims, da.zeros(shape, dtype=dtype, chunks=chunks), dict(var.attrs))
        encoding[name] = {"chunks": chunks}
    record = dict(format=STORE_FORMAT, key=key, settings=settings, axis=axis, chunk=chunk, chunks={})
    template.attrs[RECORD] = record
    for var in template.variables.values():
        var.encoding = {}
    # laid out beside, then renamed into place: a kill here leaves no half-made store
    tmp = store.with_name(f".{store.name}.{os.getpid()}.part")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        template.to_zarr(str(tmp), mode="w", compute=False, encoding=encoding, **_ZARR)
        import zarr

        record["layout"] = _layout(tmp)  # as zarr wrote it: a resumed run refuses a store whose layout changed
        record["attributes"] = _attributes(tmp)  # and one whose attributes were edited
        with _open(tmp) as laid:
            record["fixed_sha256"] = _fixed_digest(laid, axis)
        zarr.open_group(str(tmp), mode="r+", zarr_format=2).attrs[RECORD] = record
        os.replace(tmp, store)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return record


def _region_digest(region: xr.Dataset, axis: str, n: int) -> str:
    """SHA-256 of a chunk's region: the chunk's index and every variable along `axis`, names sorted."""
    h = hashlib.sha256(f"chunk {n}".encode())
    for name in sorted(str(k) for k in region.variables):
        var = region[name]
        if axis not in var.dims:
            continue
        h.update(name.encode())
        data = np.asarray(var.values)
        h.update(str(data.shape).encode())
        h.update(np.ascontiguousarray(data.astype(f"<U{TEXT_WIDTH}") if _text(var) else data).tobytes())
    return h.hexdigest()


def _open(store: Path) -> xr.Dataset:
    return xr.open_zarr(str(store), chunks=None, decode_cf=True, mask_and_scale=True, **_ZARR)


def _write_chunk(store: Path, record: dict, ds: xr.Dataset, axis: str, n: int, start: int, piece: np.ndarray) -> None:
    """Write chunk n into its region, read it back, then record its checksum and counts (the record last)."""
    import zarr

    region = ds.drop_vars([name for name, var in ds.variables.items() if axis not in var.dims])
    for name, var in region.data_vars.items():
        if _text(var):
            longest = max((len(str(s)) for s in np.asarray(var.values).ravel()), default=0)
            if longest > TEXT_WIDTH:
                raise ParameterError(f"{name} holds a text of {longest} characters: the map store keeps at most "
                                     f"{TEXT_WIDTH}")
            region[name] = var.astype(f"<U{TEXT_WIDTH}")
    for var in region.variables.values():
        var.encoding = {}
    window = slice(start, start + len(piece))
    region.to_zarr(str(store), region={axis: window}, mode="r+", **_ZARR)
    # xarray leaves an index coordinate's region as it is: write the chunk's axis values themselves, so a damaged
    # or misplaced region is repaired by recomputing it (and then checked below)
    zarr.open_array(str(store / axis), mode="r+", zarr_format=2)[window] = np.asarray(ds[axis].values)
    with _open(store) as back:
        written = back.isel({axis: window}).load()
    if not np.array_equal(np.asarray(written[axis].values), np.asarray(piece)):
        raise ParameterError(f"{store}: chunk {n + 1} did not read back at its place; the store is kept as it is")
    for name, var in region.data_vars.items():
        back = np.asarray(written[name].values)
        if back.dtype != var.dtype or not np.array_equal(back, np.asarray(var.values),
                                                         equal_nan=back.dtype.kind in "fc"):
            raise ParameterError(f"{store}: chunk {n + 1}'s {name} did not read back as computed; the store is kept "
                                 "as it is")
    record["chunks"][f"{n:05d}"] = dict(sha256=_region_digest(written, axis, n),
                                        elapsed_s=float(ds.attrs.get("elapsed_s", 0.0)),
                                        n_points=int(ds.attrs.get("n_points", 0)),
                                        n_failed=int(ds.attrs.get("n_failed", 0)))
    group = zarr.open_group(str(store), mode="r+", zarr_format=2)
    group.attrs[RECORD] = record


def _verified(store: Path, record: dict, axis: str, pieces: list, say) -> list[bool]:
    """Which chunks the store holds intact (readable, at their place, matching their checksum); why not, said."""
    starts = np.cumsum([0] + [len(p) for p in pieces])
    ours = {f"{n:05d}" for n in range(len(pieces))}
    for key in sorted(set(record["chunks"]) - ours):
        say(f"{store.name}: a record of chunk {key!r} is not of this map: dropped")
        record["chunks"].pop(key)
    try:
        whole = _open(store)
    except Exception:
        whole = None
    kept = []
    for n, piece in enumerate(pieces):
        entry = record["chunks"].get(f"{n:05d}")
        if entry is None:
            kept.append(False)
            continue
        reason = None
        if not isinstance(entry, dict) or not isinstance(entry.get("sha256"), str):
            reason = "its record is damaged"
        elif whole is None:
            reason = "the store's variables cannot be opened"
        else:
            try:
                region = whole.isel({axis: slice(starts[n], starts[n + 1])}).load()
                if axis not in region.coords or not np.array_equal(np.asarray(region[axis].values), np.asarray(piece)):
                    reason = f"its {axis} values are not the chunk's"
                elif _region_digest(region, axis, n) != entry["sha256"]:
                    reason = "its data do not match its checksum"
            except Exception as err:  # a damaged zarr chunk can fail in many ways
                reason = f"it cannot be read ({type(err).__name__})"
        if reason is not None:
            say(f"{store.name}: chunk {n + 1}: {reason}: computing it again")
            record["chunks"].pop(f"{n:05d}", None)
        kept.append(reason is None)
    if whole is not None:
        whole.close()
    return kept


def _merge(store: Path, record: dict, axis: str, n_chunks: int) -> xr.Dataset:
    """The whole map from the store, in memory, with the per-chunk counts summed."""
    keys = [f"{n:05d}" for n in range(n_chunks)]
    if sorted(record["chunks"]) != keys:
        raise ParameterError(f"{store} records other chunks than the map's {n_chunks}: the store is kept as it is")
    with _open(store) as ds:
        merged = ds.load()
    if _fixed_digest(merged, axis) != record["fixed_sha256"]:
        raise ParameterError(f"{store}: its variables not along {axis} changed while the map ran; the store is kept")
    changed = _attribute_changes(store, record)
    if changed:
        raise ParameterError(f"{store}: {changed} while the map ran; the store is kept")
    merged.attrs.pop(RECORD, None)
    for name, var in merged.variables.items():
        var.encoding = {}
        if _text(var):  # back to the narrowest width that holds the texts (the store's is fixed)
            merged[name] = var.copy(data=np.array(np.asarray(var.values).tolist(), dtype=str))
    entries = [record["chunks"][k] for k in keys]
    merged.attrs["elapsed_s"] = float(sum(e["elapsed_s"] for e in entries))
    merged.attrs["n_points"] = int(sum(e["n_points"] for e in entries))
    merged.attrs["n_failed"] = int(sum(e["n_failed"] for e in entries))
    merged.attrs["chunks"] = len(entries)
    return merged


def _check_merged(out: Path, axis: str, values: np.ndarray, merged: xr.Dataset, store: Path) -> None:
    """Read the merged result back: every value of the axis, in order, and every point (else keep the store)."""
    back = read_netcdf(out)
    if not np.array_equal(np.asarray(back[axis].values), values) or back.attrs.get("n_points") != \
            merged.attrs["n_points"]:
        raise ParameterError(f"{out} did not read back as written; the store {store.name} is kept")
