"""Writing results safely: checked destinations, no silent replacement, atomic writes, one writer per file.

Every result jaxgear writes (netCDF, figures, JSON, TOML, a map's store) goes through here:

* `check_outputs` before anything is computed: each output is distinct from the others and from
  every input, its folder exists or can be made and is writable, it is not a folder, and an
  existing file is replaced only with `overwrite` (`--overwrite`): otherwise a one-line error.
* `write_atomic`: the content is written to a fresh temporary file created exclusively in the
  destination folder (`tempfile.mkstemp`: O_CREAT | O_EXCL, so it never follows a planted link
  and is unique per run, `.<name>.<pid>.<random>.part`), flushed and fsynced, then renamed over
  the target (and the folder fsynced). A failure (a full disk, an exception in the writer)
  removes the temporary file and leaves any previous result untouched; the temporary file of a
  killed process is removed by the next run that takes the output's lock.
* `lock`: a lock file `<out>.lock` created exclusively for the time a run owns an output; a
  second run on the same output is refused in one line (a lock left by a dead process is taken
  over).

`written()` lists what this process has written, for the note printed on Ctrl-C.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable, Iterable

from jaxgear.errors import ParameterError

__all__ = ["OutputError", "check_outputs", "write_atomic", "lock", "written", "release_all", "process_alive",
           "OUTPUT_SUFFIXES"]

_written: list[str] = []
_temporaries: set[Path] = set()  # being written now
_locks: set[Path] = set()  # held now

# What each kind of output must end with (a figure's format is taken from its suffix).
OUTPUT_SUFFIXES = {"netcdf": (".nc",), "json": (".json",), "figure": (".png", ".pdf", ".svg", ".jpg"),
                   "toml": (".toml",)}


class OutputError(OSError):
    """A result could not be written (disk full, I/O error): nothing was replaced."""


def written() -> list[str]:
    """The files this process has written so far (in order)."""
    return list(_written)


def release_all() -> None:
    """Remove the temporary files being written and the locks held (a process about to be stopped)."""
    for path in list(_temporaries) + list(_locks):
        with contextlib.suppress(OSError):
            path.unlink()
    _temporaries.clear()
    _locks.clear()


def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def check_outputs(outputs: dict[str, Path | None], inputs: Iterable[Path | None] = (), *,
                  overwrite: bool = False, kinds: dict[str, str] | None = None) -> None:
    """Refuse, in one line and before any computation, outputs that cannot or may not be written.

    `outputs` maps an option name ('--out', '--plot') to its path (None: not asked for);
    `inputs` are files the run reads (a `--config`); `kinds` maps an option to the kind of
    file it must be (`OUTPUT_SUFFIXES`).
    """
    given = {name: Path(p) for name, p in outputs.items() if p is not None}
    names = list(given)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if _same(given[a], given[b]):
                raise ParameterError(f"{a} and {b} are the same file ({given[a]}): give each output its own path")
        for src in inputs:
            if src is not None and _same(given[a], Path(src)):
                raise ParameterError(f"{a} {given[a]} is an input of this run: write the result elsewhere")
    for name, path in given.items():
        kind = (kinds or {}).get(name)
        if kind and path.suffix.lower() not in OUTPUT_SUFFIXES[kind]:
            raise ParameterError(f"{name} {path} must end with {' or '.join(OUTPUT_SUFFIXES[kind])}")
        if path.is_dir():
            raise ParameterError(f"{name} {path} is a folder: give a file name")
        if path.exists() or path.is_symlink():
            if not overwrite:
                raise ParameterError(f"{name} {path} exists: give --overwrite to replace it, or another path")
            if not path.is_file():
                raise ParameterError(f"{name} {path} is not a regular file: it will not be replaced")
        _check_folder(name, path.parent)


def _check_folder(name: str, folder: Path) -> None:
    folder = Path(folder) if str(folder) else Path(".")
    probe = folder
    while not probe.exists():
        if probe.is_symlink():
            raise ParameterError(f"{name}: {probe} is a broken link, not a folder")
        probe = probe.parent
    if not probe.is_dir():
        raise ParameterError(f"{name}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ParameterError(f"{name}: the folder {probe} is not writable")


def write_atomic(path: str | Path, write: Callable[[Path], None]) -> Path:
    """`write(tmp)` into a fresh temporary file beside `path`, fsync, then rename it over `path`.

    In a distributed run only process 0 writes (every process holds the same results).
    Raises `OutputError` (one line) when the content cannot be written; the temporary file is
    removed and an existing `path` is left as it was.
    """
    from jaxgear.placement import devices

    path = Path(path)
    if not devices.is_leader():
        return path
    folder = path.parent if str(path.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".part", dir=folder)
    tmp = Path(tmp_name)
    _temporaries.add(tmp)
    try:
        os.close(fd)
        # mkstemp makes the file private (0600): give it the mode a plain write would (or the one it replaces)
        os.chmod(tmp, path.stat().st_mode & 0o7777 if path.is_file() else 0o666 & ~_umask())
        write(tmp)
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(err, OSError) and not isinstance(err, OutputError):
            raise OutputError(f"could not write {path}: {err.strerror or err} (nothing replaced)") from None
        raise
    finally:
        _temporaries.discard(tmp)
    with contextlib.suppress(OSError):  # the rename itself is durable once the folder is synced
        dir_fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    _written.append(str(path))
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def process_alive(pid: int) -> bool:
    """Whether process `pid` is running (a lock or temporary file of a process that is gone may be taken over)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def lock(paths: Iterable[Path | None]):
    """Hold `<path>.lock` for each output for the duration; refuse (one line) if another live run holds one."""
    from jaxgear.placement import devices

    held = []
    try:
        if devices.is_leader():
            for path in paths:
                if path is None:
                    continue
                held.append(_acquire(Path(path)))
        yield
    finally:
        for lock_path in held:
            with contextlib.suppress(OSError):
                lock_path.unlink()
            _locks.discard(lock_path)


def _sweep_leftovers(path: Path) -> None:
    """Remove temporaries of `path` left by killed runs (their process is gone): files, and folders (a map's store
    being laid out); a live run's are kept."""
    folder = path.parent if str(path.parent) else Path(".")
    for tmp in folder.glob(f".{path.name}.*.part"):
        parts = tmp.name[len(path.name) + 2:].split(".")
        if parts and parts[0].isdigit() and not process_alive(int(parts[0])):
            if tmp.is_dir() and not tmp.is_symlink():
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    tmp.unlink()


def _acquire(path: Path) -> Path:
    lock_path = path.with_name(path.name + ".lock")
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(2):
        try:
            fd = os.open(lock_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(lock_path.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and process_alive(pid):
                raise ParameterError(f"{path} is being written by another run (pid {pid}, {lock_path}): wait for "
                                     "it, or choose another output") from None
            with contextlib.suppress(OSError):  # a lock left by a dead process
                lock_path.unlink()
            continue
        with os.fdopen(fd, "w") as handle:
            handle.write(str(os.getpid()))
        _locks.add(lock_path)
        _sweep_leftovers(path)
        return lock_path
    raise ParameterError(f"{path}: could not take its lock {lock_path}")
