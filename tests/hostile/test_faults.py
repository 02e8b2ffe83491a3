"""Faults around the outputs: no result is lost, replaced silently, half-written, or written twice at once."""

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import pytest
import xarray as xr

from jaxgear.cli import main
from jaxgear.io import files

QUICK = ["simulate", "--transient-periods", "5"]


def quick(rpm="4000", periods="10"):
    return [*QUICK, "--rpm", rpm, "--periods", periods]


def _run(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "jaxgear", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


def test_an_existing_result_is_replaced_only_with_overwrite(tmp_path, capsys):
    out = tmp_path / "r.nc"
    assert main([*quick(), "--out", str(out)]) == 0
    first = out.read_bytes()
    assert main([*quick("4100"), "--out", str(out)]) == 2
    assert "exists: give --overwrite" in capsys.readouterr().err and out.read_bytes() == first
    assert main([*quick("4100"), "--out", str(out), "--overwrite"]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.attrs["rpm"] == 4100.0
    assert not list(tmp_path.glob(".*.part")) and not list(tmp_path.glob("*.lock"))


def test_a_planted_link_at_the_old_temporary_name_is_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "r.nc.part").symlink_to(victim)  # the predictable name earlier versions wrote through
    assert main([*quick(), "--out", str(tmp_path / "r.nc")]) == 0
    assert victim.read_text() == "precious" and (tmp_path / "r.nc").stat().st_size > 1000


def test_a_full_disk_leaves_the_previous_result_untouched(tmp_path, monkeypatch, capsys):
    out = tmp_path / "r.nc"
    out.write_bytes(b"previous result")

    def full(self, path, *a, **k):
        Path(path).write_bytes(b"half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", full)
    assert main([*quick(), "--out", str(out), "--overwrite"]) == 4
    err = capsys.readouterr().err
    assert "No space left on device" in err and "nothing replaced" in err and err.count("\n") == 1
    assert out.read_bytes() == b"previous result"
    assert not list(tmp_path.glob(".*.part"))


def test_a_second_run_on_the_same_output_is_refused_while_the_first_holds_it(tmp_path, capsys):
    out = tmp_path / "r.nc"
    (tmp_path / "r.nc.lock").write_text(str(os.getpid()))  # a live run (this one) holds it
    assert main([*quick(), "--out", str(out)]) == 2
    assert "is being written by another run" in capsys.readouterr().err and not out.exists()
    (tmp_path / "r.nc.lock").write_text("999999999")  # left by a process that is gone: taken over
    assert main([*quick(), "--out", str(out)]) == 0 and out.exists() and not (tmp_path / "r.nc.lock").exists()


@pytest.mark.slow
def test_two_concurrent_runs_do_not_both_report_writing(tmp_path):
    out = tmp_path / "r.nc"
    args = ["bifurcation", "--rpm", "3000:3500:2", "--transient-periods", "200", "--periods", "200", "--out", str(out)]
    first = _run(*args)
    deadline = time.time() + 120
    while not (tmp_path / "r.nc.lock").exists():
        assert first.poll() is None and time.time() < deadline
        time.sleep(0.05)
    second = _run(*args)
    out2, err2 = second.communicate(timeout=120)
    out1, _ = first.communicate(timeout=300)
    assert first.returncode == 0 and "wrote" in out1
    assert second.returncode == 2 and "is being written by another run" in err2 and "wrote" not in out2


def test_a_killed_write_leaves_no_half_file_and_its_leftovers_are_swept(tmp_path):
    out = tmp_path / "r.nc"
    out.write_bytes(b"previous result")
    proc = _run(*quick(periods="3000"), "--out", str(out), "--overwrite")
    deadline = time.time() + 120
    while not (tmp_path / "r.nc.lock").exists():
        assert proc.poll() is None and time.time() < deadline
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert out.read_bytes() == b"previous result"  # the kill came before the rename: the old file stands
    leftover = tmp_path / f".r.nc.{proc.pid}.abcd.part"
    leftover.write_bytes(b"x" * 1000)  # what a kill during the write itself leaves
    assert main([*quick(), "--out", str(out), "--overwrite"]) == 0
    assert not leftover.exists() and not (tmp_path / "r.nc.lock").exists()


def test_ctrl_c_exits_130_with_a_note(tmp_path):
    proc = _run(*quick(periods="3000"), "--out", str(tmp_path / "r.nc"))
    deadline = time.time() + 120
    while not (tmp_path / "r.nc.lock").exists():
        assert proc.poll() is None and time.time() < deadline
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted (Ctrl-C); nothing was written" in err and "Traceback" not in err
    assert not (tmp_path / "r.nc").exists() and not (tmp_path / "r.nc.lock").exists()


@pytest.mark.parametrize("delay", [0.3, 1.2])
def test_ctrl_c_while_the_command_starts_exits_130_without_a_traceback(tmp_path, delay):
    # during the imports: once a traceback, once swallowed by a JAX gc callback (the run then wrote its result)
    proc = _run(*quick(), "--out", str(tmp_path / "r.nc"))
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted (Ctrl-C); nothing was written" in err and "Traceback" not in err
    assert not (tmp_path / "r.nc").exists()


@pytest.mark.slow
def test_diverged_batches_and_searches_are_written_and_exit_3(tmp_path, capsys):
    bad = ["--steps", "48", "--transient-periods", "20", "--periods", "10"]
    assert main(["lyapunov", "--rpm", "3000", *bad, "--out", str(tmp_path / "l.nc")]) == 3
    assert (tmp_path / "l.nc").exists() and "1 of 1 points diverged" in capsys.readouterr().err
    out = tmp_path / "o.json"
    assert main(["optimise", "--rpm", "3000", *bad, "--bounds", "1e7:1e9", "--max-evaluations", "3",
                 "--out", str(out)]) == 3
    assert out.exists() and "diverged" in capsys.readouterr().err


def test_write_atomic_removes_its_temporary_file_when_the_writer_fails(tmp_path):
    target = tmp_path / "t.json"
    target.write_text("old")

    def broken(tmp):
        tmp.write_text("partial")
        raise RuntimeError("writer failed")

    with pytest.raises(RuntimeError):
        files.write_atomic(target, broken)
    assert target.read_text() == "old" and not list(tmp_path.glob(".*.part"))


def test_results_get_the_mode_of_a_plain_write(tmp_path):
    old = os.umask(0o022)
    try:
        files.write_atomic(tmp_path / "a.json", lambda tmp: tmp.write_text("{}"))
        assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644
        (tmp_path / "b.json").write_text("old")
        os.chmod(tmp_path / "b.json", 0o664)
        files.write_atomic(tmp_path / "b.json", lambda tmp: tmp.write_text("{}"))
        assert (tmp_path / "b.json").stat().st_mode & 0o777 == 0o664  # a replaced file keeps its mode
    finally:
        os.umask(old)


def test_compiled_programs_are_dropped_near_the_kernel_mapping_limit():
    """A process that compiles many programs (a notebook, a search, this suite) would abort in LLVM
    once it holds vm.max_map_count mappings; near it, a sweep or simulate drops JAX's caches first."""
    from jaxgear.placement import memory

    n, limit = memory.code_mappings()
    if n == 0:
        pytest.skip("this system does not show /proc/self/maps")
    assert 0 < n < limit
    f = jax.jit(lambda x: x + 1.0)
    f(1.0)
    assert not memory.release_compiled_code()  # far from the limit: kept
    assert f._cache_size() == 1
    assert memory.release_compiled_code(fraction=n / limit / 2)  # "near" it
    assert f._cache_size() == 0
