"""A chunked map's store under damage: every stored chunk is verified before it is merged, or refused in one line."""

import json
import os
import re
import shutil

import numpy as np
import pytest
import xarray as xr

from jaxgear.io.store import RECORD, run_chunked
from jaxgear.params import ParameterError

AXIS = "stiffness"
VALUES = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
SETTINGS = dict(model="fake", speeds=[1, 2, 3])


class Stop(Exception):
    pass


def fake_run(stop_after=None):
    """A sweep stand-in: each value of the axis gives a row of 3 'speeds' (value * speed)."""
    calls = []

    def run(part):
        if stop_after is not None and len(calls) >= stop_after:
            raise Stop()
        calls.append(part.tolist())
        speeds = np.array([1.0, 2.0, 3.0])
        return xr.Dataset({"mle": ((AXIS, "rpm"), part[:, None] * speeds[None, :], dict(units="1/s"))},
                          coords={AXIS: part, "rpm": speeds}, attrs=dict(n_points=3 * len(part), n_failed=0,
                                                                          elapsed_s=0.0, gear=2))

    run.calls = calls
    return run


def interrupted(tmp_path, n=3):
    """A store holding n finished chunks of one value each, as a killed run leaves it."""
    out = tmp_path / "map.nc"
    with pytest.raises(Stop):
        run_chunked(fake_run(stop_after=n), AXIS, VALUES, 3, 1, out, SETTINGS, notes=lambda s: None)
    return out, tmp_path / "map.nc.zarr"


def attrs_of(store):
    return json.loads((store / ".zattrs").read_text())


def set_attrs(store, attrs):
    (store / ".zattrs").write_text(json.dumps(attrs))


def resume(out, said=None):
    run = fake_run()
    say = said.append if said is not None else (lambda text: None)
    ds = run_chunked(run, AXIS, VALUES, 3, 1, out, SETTINGS, resume=True, notes=say)
    return ds, run.calls


def expected():
    return VALUES[:, None] * np.array([1.0, 2.0, 3.0])[None, :]


def test_an_intact_store_resumes_with_only_the_missing_chunks(tmp_path):
    out, store = interrupted(tmp_path)
    ds, calls = resume(out)
    assert calls == [[4.0], [5.0]]
    np.testing.assert_array_equal(ds["mle"].values, expected())
    assert not store.exists() and out.exists()


@pytest.mark.parametrize("damage, reason", [
    ("garbage", "cannot be read"),
    ("truncated", "cannot be read"),
    ("missing", "do not match its checksum"),
    ("copied", "do not match its checksum"),
    ("copied_with_entry", "values are not the chunk's"),
    ("entry", "its record is damaged"),
])
def test_a_damaged_chunk_is_computed_again_never_merged(tmp_path, damage, reason):
    out, store = interrupted(tmp_path)
    part = store / "mle" / "1.0"  # chunk 2's region of the exponent (zarr chunk files are named by chunk index)
    attrs = attrs_of(store)
    chunks = attrs[RECORD]["chunks"]
    if damage == "garbage":
        part.write_bytes(os.urandom(2000))
    elif damage == "truncated":
        part.write_bytes(part.read_bytes()[:10])
    elif damage == "missing":
        part.unlink()
    elif damage == "copied":
        shutil.copy(store / "mle" / "0.0", part)
    elif damage == "copied_with_entry":  # the region's files and its record all from slot 0: a chunk in the wrong place
        shutil.copy(store / "mle" / "0.0", part)
        shutil.copy(store / AXIS / "0", store / AXIS / "1")
        chunks["00001"] = dict(chunks["00000"])
    elif damage == "entry":
        chunks["00001"] = "nonsense"
    set_attrs(store, attrs)
    said = []
    ds, calls = resume(out, said)
    assert [2.0] in calls and any(reason in line and "chunk 2" in line for line in said), said
    np.testing.assert_array_equal(ds[AXIS].values, VALUES)  # no value twice, none in the wrong place
    np.testing.assert_array_equal(ds["mle"].values, expected())


@pytest.mark.parametrize("attrs, message", [
    ("[1, 2, 3]", "has no readable zarr metadata"),
    ("not json at all", "has no readable zarr metadata"),
    ('{"other": 1}', "is not a jaxgear map store"),
    ('{"jaxgear_store": {"key": "something else", "format": 3, "chunks": {}}}', "was made with other settings"),
    (None, "has no readable zarr metadata"),
])
def test_a_store_that_is_not_this_runs_is_refused_in_one_line(tmp_path, attrs, message):
    out, store = interrupted(tmp_path)
    if attrs is None:
        (store / ".zgroup").unlink()
    else:
        (store / ".zattrs").write_text(attrs)
    before = sorted(str(p.relative_to(store)) for p in store.rglob("*"))
    with pytest.raises(ParameterError, match=message):
        resume(out)
    assert sorted(str(p.relative_to(store)) for p in store.rglob("*")) == before and not out.exists()  # evidence kept


def test_a_store_of_an_older_version_is_refused(tmp_path):
    out, store = interrupted(tmp_path)
    attrs = attrs_of(store)
    del attrs[RECORD]["format"]
    set_attrs(store, attrs)
    with pytest.raises(ParameterError, match="another version of jaxgear"):
        resume(out)


def test_a_store_of_the_netcdf_parts_layout_is_refused(tmp_path):
    out = tmp_path / "map.nc"
    (tmp_path / "map.nc.parts").mkdir()
    (tmp_path / "map.nc.parts" / "manifest.json").write_text('{"key": "k", "format": 2, "chunks": {}}')
    with pytest.raises(ParameterError, match="another version of jaxgear"):
        resume(out)


def test_without_resume_an_interrupted_store_is_not_touched(tmp_path):
    out, store = interrupted(tmp_path)
    with pytest.raises(ParameterError, match="add --resume"):
        run_chunked(fake_run(), AXIS, VALUES, 3, 1, out, SETTINGS, notes=lambda s: None)


def test_two_runs_are_kept_out_of_one_store(tmp_path):
    out, store = interrupted(tmp_path)
    (tmp_path / "map.nc.zarr.lock").write_text(str(os.getpid()))
    with pytest.raises(ParameterError, match="is being written by another run"):
        resume(out)
    (tmp_path / "map.nc.zarr.lock").unlink()
    ds, _ = resume(out)
    np.testing.assert_array_equal(ds["mle"].values, expected())


def test_a_file_in_the_way_of_the_store_is_refused(tmp_path):
    out = tmp_path / "map.nc"
    (tmp_path / "map.nc.zarr").write_text("a file")
    with pytest.raises(ParameterError, match="it is not a folder"):
        run_chunked(fake_run(), AXIS, VALUES, 3, 1, out, SETTINGS, resume=True, notes=lambda s: None)


def test_the_store_is_removed_only_after_the_merged_result_reads_back(tmp_path, monkeypatch):
    out, store = interrupted(tmp_path)
    import jaxgear.io.store as store_module

    def bad_read(path):
        ds = xr.open_dataset(path).load()
        return ds.isel({AXIS: slice(0, 2)}) if str(path) == str(out) else ds

    monkeypatch.setattr(store_module, "read_netcdf", bad_read)
    with pytest.raises(ParameterError, match="did not read back as written"):
        resume(out)
    assert store.exists()


def test_an_interrupted_store_opens_with_xarray_and_shows_its_finished_rows(tmp_path):
    out, store = interrupted(tmp_path)
    with xr.open_zarr(str(store), zarr_format=2, consolidated=False) as ds:
        assert ds.sizes[AXIS] == 5 and list(ds[AXIS].values) == list(VALUES)
        np.testing.assert_array_equal(ds["mle"].values[:3], expected()[:3])


def _edit_array_metadata(store, name, **changes):
    meta = json.loads((store / name / ".zarray").read_text())
    meta.update(changes)
    (store / name / ".zarray").write_text(json.dumps(meta))


@pytest.mark.parametrize("damage, message", [
    ("dtype", "the dtype of mle is"),
    ("fill_value", "the fill_value of mle is"),
    ("array_gone", "the array mle is missing"),
    ("speeds", "not along the chunked axis"),
    ("link", "is a link"),
])
def test_a_store_whose_layout_was_changed_is_refused_never_merged(tmp_path, damage, message):
    out, store = interrupted(tmp_path)
    if damage == "dtype":  # the chunk would be cast into it silently
        _edit_array_metadata(store, "mle", dtype="<i8", fill_value=0)
    elif damage == "fill_value":
        _edit_array_metadata(store, "mle", fill_value=0)
    elif damage == "array_gone":
        (store / "mle" / ".zarray").unlink()
    elif damage == "speeds":  # written once, when the store was laid out: not a chunk's to repair
        import zarr

        zarr.open_array(str(store / "rpm"), mode="r+", zarr_format=2)[:] = [1.0, 2.0, 9.0]
    elif damage == "link":
        moved = tmp_path / "elsewhere.zarr"
        store.rename(moved)
        store.symlink_to(moved, target_is_directory=True)
    with pytest.raises(ParameterError, match=message):
        resume(out)
    assert not out.exists()


def _edit_attributes(path, **changes):
    attrs = json.loads((path / ".zattrs").read_text())
    attrs.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del attrs[key]
    (path / ".zattrs").write_text(json.dumps(attrs))


@pytest.mark.parametrize("edit, message", [
    (lambda store: _edit_attributes(store / "mle", units="N/m"), "mle's attribute units is 'N/m' (laid out as '1/s')"),
    (lambda store: _edit_attributes(store / "mle", long_name="something"), "mle's attribute long_name was added"),
    (lambda store: _edit_attributes(store / "mle", units=None), "mle's attribute units was removed"),
    (lambda store: _edit_attributes(store, gear=1), "the store's attribute gear is '1' (laid out as '2')"),
    (lambda store: _edit_attributes(store, **{"evil\nsecond line": 1}), "the store's attribute 'evil\\nsecond line' was added"),
], ids=["array-units", "array-added", "array-removed", "group", "newline-in-a-name"])
def test_a_store_whose_attributes_were_edited_is_refused_never_merged(tmp_path, edit, message):
    """Every attribute that would reach the result (the group's, each array's) is as the store was laid out."""
    out, store = interrupted(tmp_path)
    edit(store)
    with pytest.raises(ParameterError, match=re.escape(message)) as refused:
        resume(out)
    assert "\n" not in str(refused.value)  # one line
    assert not out.exists() and store.exists()


def test_a_record_of_a_chunk_the_map_does_not_have_is_dropped(tmp_path):
    out, store = interrupted(tmp_path)
    attrs = attrs_of(store)
    attrs[RECORD]["chunks"]["00007"] = dict(attrs[RECORD]["chunks"]["00000"])
    set_attrs(store, attrs)
    said = []
    ds, calls = resume(out, said)
    assert calls == [[4.0], [5.0]] and any("'00007' is not of this map" in line for line in said)
    assert ds.attrs["n_points"] == 15 and ds.attrs["chunks"] == 5


def test_a_store_half_laid_out_by_a_killed_run_is_removed(tmp_path):
    half = tmp_path / ".map.nc.zarr.999999999.part"  # what a kill during the lay-out leaves (a pid that is gone)
    (half / "mle").mkdir(parents=True)
    ds = run_chunked(fake_run(), AXIS, VALUES, 3, 1, tmp_path / "map.nc", SETTINGS, notes=lambda s: None)
    np.testing.assert_array_equal(ds["mle"].values, expected())
    assert not half.exists()
