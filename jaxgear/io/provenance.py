"""Where a result came from: the jaxgear version, the command line, the time, the stamp; as CF-style attributes.

Every netCDF file and every figure jaxgear writes carries these, so a file found later says
which code and which command made it (CF conventions' `history` and `source`), and whether
the code of today would still make it (`jaxgear_stamp`: `jaxgear.io.stamp`).
"""

from __future__ import annotations

import datetime
import shlex
import sys
from importlib import metadata

__all__ = ["version", "command_line", "command_argv", "running_command", "set_command_line", "attributes"]

_command: list[str] | None = None


def version() -> str:
    """The installed jaxgear's version (from the package's metadata; the source tree's when not installed)."""
    try:
        return metadata.version("jaxgear")
    except metadata.PackageNotFoundError:
        from jaxgear import __version__

        return __version__


def set_command_line(argv: list[str] | None) -> None:
    """Record the command line of the `jaxgear` command now running (`cli.main` calls it)."""
    global _command
    _command = None if argv is None else ["jaxgear", *argv]


def running_command() -> bool:
    """True while the `jaxgear` command runs in this process."""
    return _command is not None


def command_argv() -> list[str]:
    """The command making this result as ``[program, *arguments]``: ``jaxgear`` and its arguments, else the
    script's path (relative to the project's root, `stamp.program`) and its arguments: the settings a
    result's stamp hashes."""
    if _command is not None:
        return list(_command)
    from jaxgear.io.stamp import program

    return [program(), *sys.argv[1:]]


def command_line() -> str:
    """The command that is making this result: the `jaxgear` command's arguments, else the Python program's."""
    argv = _command if _command is not None else [sys.argv[0] if sys.argv and sys.argv[0] else "python", *sys.argv[1:]]
    return shlex.join(str(a) for a in argv)


def attributes() -> dict[str, str]:
    """Global attributes of a result file: CF's Conventions, source and history, jaxgear_version, and
    jaxgear_stamp (the stamp as JSON text: `jaxgear.io.stamp`)."""
    import json

    from jaxgear.io import stamp

    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    return {"Conventions": "CF-1.10", "source": f"jaxgear {version()}", "jaxgear_version": version(),
            "history": f"{now}: {command_line()}", "jaxgear_stamp": json.dumps(stamp.make(), sort_keys=True)}
