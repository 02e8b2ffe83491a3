"""The stamp every result carries, and the rule that a stamp that does not match is a rerun.

A stamp says which code made a result and from which settings, so that a result found later can
be checked against the code of today (`stale`) without being recomputed:

* ``version``: jaxgear's version;
* ``commit``: the git commit of the source tree, ``+dirty`` after it when `jaxgear/` or the
  program had uncommitted changes; ``None`` where the code is not a git checkout (a wheel);
* ``program``: ``jaxgear`` (the command) or the script's path relative to the project's root;
* ``settings``: a hash of the command line ``[program, *arguments]``: a study's settings are its
  arguments together with its program's code, which ``code`` covers;
* ``code``: for every jaxgear module the process had imported, and for the program's own file, a
  hash of its *code*: the syntax tree with docstrings dropped (comments never reach it), so an
  edit of prose leaves results current and any edit that can change a number makes them stale.

The rule (`stale`): a result is current when its stamp exists, its version is this version, its
settings hash is that of the command that would make it now, and every module it recorded still
has the code it had. The commit is recorded for the reader, not compared: a commit that only
touches documentation leaves results current.

Where it is kept: a netCDF result's ``jaxgear_stamp`` attribute and a JSON result's
``provenance.jaxgear_stamp`` (JSON text), and in a figure's or page's text as
``jaxgear-stamp:<base64 of the JSON>`` (PNG/SVG/PDF metadata, a Markdown comment), which
`read` finds in any file.
"""

from __future__ import annotations

import ast
import base64
import functools
import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Mapping, Sequence

__all__ = ["ROOT", "code_hash", "settings_hash", "program", "make", "encode", "decode", "read", "stale", "MARKER"]

# the project's root: the folder holding the jaxgear package (the repository in a source checkout)
ROOT = Path(__file__).resolve().parents[2]

MARKER = "jaxgear-stamp:"
_MARKED = re.compile(rb"jaxgear-stamp:([A-Za-z0-9+/=]+)")
_DIGITS = 16  # hex digits kept of each sha256: 64 bits, no accidental collision among a project's files


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:_DIGITS]


def _without_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


def _canonical(node) -> str:
    """The tree as text that Python versions agree on: `ast.dump`'s form changes (3.13 leaves empty fields
    out, 3.12 added fields), so fields that are empty or None are left out here in every version."""
    if isinstance(node, ast.AST):
        fields = [f"{name}={_canonical(value)}" for name in node._fields
                  if (value := getattr(node, name, None)) is not None and value != []]
        return f"({type(node).__name__} {' '.join(fields)})"
    if isinstance(node, list):
        return "[" + ",".join(map(_canonical, node)) + "]"
    return repr(node)


@functools.lru_cache(maxsize=512)
def _code_hash_cached(path: str, mtime_ns: int, size: int) -> str:
    data = Path(path).read_bytes()
    try:
        tree = _without_docstrings(ast.parse(data))
    except (SyntaxError, ValueError, RecursionError):
        return _sha(data)
    return _sha(_canonical(tree).encode())


def code_hash(path: str | Path) -> str | None:
    """Hash of a Python file's code (its syntax tree without docstrings); None if the file is gone."""
    try:
        st = Path(path).stat()
    except OSError:
        return None
    return _code_hash_cached(str(Path(path).resolve()), st.st_mtime_ns, st.st_size)


def _key(path: Path) -> str:
    """A file's name in a stamp: relative to ROOT where it lies below it, else its absolute path."""
    path = path.resolve()
    try:
        return path.relative_to(ROOT).as_posix()
    except ValueError:
        return path.as_posix()


def _path_of(key: str) -> Path:
    if key.startswith("jaxgear") and "/" not in key and not key.endswith(".py"):  # a module's dotted name
        parts = key.split(".")
        module = ROOT.joinpath(*parts).with_suffix(".py")
        return module if module.exists() else ROOT.joinpath(*parts, "__init__.py")
    path = Path(key)
    return path if path.is_absolute() else ROOT / path


def program(argv0: str | None = None) -> str:
    """The program making results in this process: ``jaxgear`` for the command, else the script (as `_key`)."""
    from jaxgear.io import provenance

    if provenance.running_command():
        return "jaxgear"
    argv0 = sys.argv[0] if argv0 is None and sys.argv else argv0
    if not argv0 or argv0 in ("-c", "-m") or not Path(argv0).is_file():
        return argv0 or "python"
    return _key(Path(argv0))


def settings_hash(command: Sequence[str]) -> str:
    """Hash of a command line ``[program, *arguments]`` (the settings of the study it runs)."""
    return _sha(json.dumps([str(a) for a in command]).encode())


def _loaded_code() -> dict[str, str]:
    """{name: code hash} of the jaxgear modules imported in this process, and of the running script."""
    code = {}
    for name, module in sorted(sys.modules.items()):
        file = getattr(module, "__file__", None)
        if (name == "jaxgear" or name.startswith("jaxgear.")) and file and file.endswith(".py"):
            h = code_hash(file)
            if h is not None:
                code[name] = h
    prog = program()
    if prog.endswith(".py"):
        h = code_hash(_path_of(prog))
        if h is not None:
            code[prog] = h
    return code


@functools.lru_cache(maxsize=1)
def _commit() -> str | None:
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "jaxgear", "examples"],
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def make(command: Sequence[str] | None = None) -> dict:
    """The stamp of a result made now by this process (its command line unless `command` is given)."""
    from jaxgear.io import provenance

    command = list(command) if command is not None else provenance.command_argv()
    return {"version": provenance.version(), "commit": _commit(), "program": command[0] if command else program(),
            "settings": settings_hash(command), "code": _loaded_code()}


def encode(stamp: Mapping) -> str:
    """The stamp as text for a figure's metadata or a page: ``jaxgear-stamp:<base64 of its JSON>``."""
    return MARKER + base64.b64encode(json.dumps(stamp, sort_keys=True).encode()).decode()


def decode(text: str | bytes) -> dict | None:
    """The stamp in a text that holds one (`encode`'s form, or the JSON itself); None if there is none."""
    raw = text.encode() if isinstance(text, str) else text
    found = _MARKED.search(raw)
    try:
        if found:
            return json.loads(base64.b64decode(found.group(1)))
        value = json.loads(raw)
    except (ValueError, TypeError):
        return None
    return value if isinstance(value, dict) and "code" in value else None


def read(path: str | Path) -> dict | None:
    """The stamp a result file carries (netCDF, JSON, a figure, a page); None where it has none."""
    path = Path(path)
    if path.suffix == ".nc":
        import xarray as xr

        with open(path, "rb") as handle:
            engine = "scipy" if handle.read(3) == b"CDF" else "h5netcdf"
        with xr.open_dataset(path, engine=engine) as ds:
            text = ds.attrs.get("jaxgear_stamp")
        return decode(str(text)) if text is not None else None
    if path.suffix == ".json":
        try:
            data = json.loads(path.read_text())
        except ValueError:
            return None
        text = data.get("provenance", {}).get("jaxgear_stamp") if isinstance(data, dict) else None
        return decode(text) if isinstance(text, str) else None
    if path.suffix == ".png":  # text chunks may be compressed (zTXt): read them through Pillow
        from PIL import Image

        with Image.open(path) as image:
            texts = dict(getattr(image, "text", {}) or {})
        return next((s for s in map(decode, texts.values()) if s is not None), None)
    return decode(path.read_bytes())


def stale(stamp: Mapping | None, command: Sequence[str] | None = None) -> list[str]:
    """Why a result with `stamp` is out of date: [] when it is current.

    Compared: the version, the settings hash with `command`'s (when given: the command that
    would make the result now), and the code of every module and script the stamp recorded
    with the files of today. A module that is gone is a change.
    """
    from jaxgear.io import provenance

    if not stamp:
        return ["no stamp (made before stamps, or not by jaxgear)"]
    reasons = []
    if stamp.get("version") != provenance.version():
        reasons.append(f"made by jaxgear {stamp.get('version')}, this is {provenance.version()}")
    if command is not None and stamp.get("settings") != settings_hash(command):
        reasons.append(f"made with other settings than `{' '.join(map(str, command))}`")
    changed = [name for name, h in sorted(dict(stamp.get("code") or {}).items()) if code_hash(_path_of(name)) != h]
    if not stamp.get("code"):
        reasons.append("its stamp records no code")
    elif changed:
        shown = ", ".join(changed[:6]) + (f" and {len(changed) - 6} more" if len(changed) > 6 else "")
        reasons.append(f"code changed since: {shown}")
    return reasons
