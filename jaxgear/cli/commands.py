"""The `jaxgear` command line: every command runs any model (`--model`), writes its results and a figure.

Exit codes, the same for every command (`EXIT_CODES`): 0 done; 2 a user mistake (one line on
stderr, nothing computed, nothing overwritten); 3 a result was written but some points diverged
or failed (the count on stderr); 4 a result could not be written (disk full, I/O error: nothing
replaced); 130 interrupted (Ctrl-C, with a note of what was kept). An existing output is
replaced only with `--overwrite`; every output is checked before anything is computed.

This module holds the application (`app`, its placement options) and `main`, which turns every failure
into one line and its exit code; the commands live one group to a module: `point` (params, simulate),
`sweeps` (bifurcation, lyapunov, continuation, map), `gradients` (sensitivity, optimise),
`transmission` (shift, accelerations), `describe`, `basins` (basins, fractions); `results` holds what they
share (exit codes, outputs, figures, failed points, progress).
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import threading
from typing import Optional

import typer
from typer.exceptions import Abort, TyperException

from jaxgear import progress as reporting
from jaxgear.cli.results import EXIT_CODES, EXIT_INTERRUPTED, EXIT_UNWRITTEN, EXIT_USAGE
from jaxgear.io.files import OutputError, release_all, written
from jaxgear.io.provenance import set_command_line, version
from jaxgear.errors import ParameterError, WaitError

EPILOG = ("Exit codes: " + "; ".join(f"{code} {text}" for code, text in EXIT_CODES.items())
          + ". An existing output is replaced only with --overwrite.")

app = typer.Typer(
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="jaxgear: differentiable, vectorised simulation of nonlinear gear-transmission dynamics.",
    epilog=EPILOG,
    no_args_is_help=True,
)


def _show_version(value: bool) -> None:
    if value:
        typer.echo(f"jaxgear {version()}")
        raise typer.Exit()


@app.callback()
def setup(
    show_version: bool = typer.Option(False, "--version", callback=_show_version, is_eager=True, help="Print jaxgear's version and exit."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress at all, not even the summary line (also accepted after the command). Without it: a live bar in a terminal, else one summary line on stderr at the end."),
    devices: Optional[int] = typer.Option(None, "--devices", help="XLA devices this host is split into (default: one per core; a GPU is used when present)."),
    distributed: bool = typer.Option(False, "--distributed", help="Join a multi-process run (jax.distributed): from the cluster's environment, or from the three options below."),
    coordinator: Optional[str] = typer.Option(None, "--coordinator", help="Distributed: host:port of process 0."),
    num_processes: Optional[int] = typer.Option(None, "--num-processes", help="Distributed: how many processes."),
    process_id: Optional[int] = typer.Option(None, "--process-id", help="Distributed: this process's index, 0 .. N-1."),
    wait_timeout: Optional[float] = typer.Option(None, "--wait-timeout", help="Distributed: seconds to wait for the other processes, to join (default 300) and at each gather (default a day)."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Compile every program anew: no persistent compilation cache (also JAXGEAR_CACHE=0). By default compiled programs are kept per CPU in ~/.cache/jaxgear/xla (JAXGEAR_CACHE_DIR to move it)."),
):
    """jaxgear's own options: the placement they ask for is made as the command starts (`_place`)."""
    reporting.quiet(quiet)
    if wait_timeout is not None and not (distributed or coordinator is not None or num_processes is not None
                                         or process_id is not None):
        raise ParameterError("--wait-timeout is for a distributed run: give it with --distributed or --coordinator")
    _placement.clear()
    _placement.update(devices=devices, distributed=distributed, coordinator=coordinator,
                      num_processes=num_processes, process_id=process_id, wait_timeout=wait_timeout, no_cache=no_cache)


# The options of `setup`, applied by `_place` when the command starts, after its own options are parsed: a usage
# mistake or `--help` answers without loading JAX (docs/performance.md, start-up).
_placement: dict = {}


def _place() -> None:
    """Split the host into devices, join a distributed run, switch the compilation cache: `setup`'s options."""
    from jaxgear import placement
    from jaxgear.placement import compile_cache
    from jaxgear.placement import devices as placement_devices

    o = _placement
    placement.configure(o["devices"], strict=o["devices"] is not None or "JAXGEAR_DEVICES" in os.environ)
    if o["distributed"] or any(o[k] is not None for k in ("coordinator", "num_processes", "process_id")):
        placement.initialize(o["coordinator"], o["num_processes"], o["process_id"], timeout=o["wait_timeout"])
        if not placement_devices.is_leader():  # process 0 reports and writes the files; the others compute
            sys.stdout = open(os.devnull, "w")
    if o["no_cache"]:
        compile_cache.disable()
    else:  # after the placement: its probe compiles, which starts the XLA backend
        compile_cache.enable()


def _placed(function):
    """The command `function`, placing the work first (typer reads the signature of `function` itself)."""

    @functools.wraps(function)
    def command(*args, **kwargs):
        _place()
        return function(*args, **kwargs)

    return command


from jaxgear.cli import gradients, point, sweeps, transmission  # noqa: E402  (one module per group of commands)
from jaxgear.cli.basins import basins_command, fractions_command  # noqa: E402
from jaxgear.cli.describe import describe_command  # noqa: E402

for _name, _command_function in (
        ("params", point.params), ("simulate", point.simulate), ("bifurcation", sweeps.bifurcation),
        ("lyapunov", sweeps.lyapunov_command), ("continuation", sweeps.continuation_command),
        ("map", sweeps.chaos_map), ("sensitivity", gradients.sensitivity_command),
        ("optimise", gradients.optimise_command), ("shift", transmission.shift_command),
        ("accelerations", transmission.accelerations_command), ("describe", describe_command),
        ("basins", basins_command), ("fractions", fractions_command)):
    app.command(_name)(_placed(_command_function))


def _kept() -> str:
    from jaxgear.io.store import in_progress

    files, stores = written(), in_progress()
    if not files and not stores:
        return "nothing was written"
    note = f"kept {len(files)} file(s) written before it: {', '.join(files[-3:])}" if files else "no file written"
    if stores:
        note += f"; the finished chunks stay in {stores[0]}: --resume continues the map"
    return note


def main(argv: list[str] | None = None) -> int:
    """Entry point: runs the command and turns every failure into one line on stderr and an exit code of `EXIT_CODES`.

    The command runs in a worker thread while this (main) thread waits: Ctrl-C is then taken
    at once, even during a long compiled computation (a signal reaches only the main thread, and
    only between Python steps), with a note of what was kept, the locks and temporary files
    released, and exit code 130.
    """
    result: dict = {}
    set_command_line(list(sys.argv[1:] if argv is None else argv))
    if threading.current_thread() is threading.main_thread():
        # from here on Ctrl-C is a KeyboardInterrupt in the wait below (jaxgear.interrupt ended the process till now)
        signal.signal(signal.SIGINT, signal.default_int_handler)

    def work():
        result["code"] = _run(argv)

    worker = threading.Thread(target=work, name="jaxgear-command", daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            worker.join(0.1)
    except KeyboardInterrupt:
        note = f"error: interrupted (Ctrl-C); {_kept()}\n"
        reporting.abandon()
        release_all()
        os.write(2, note.encode())
        os._exit(EXIT_INTERRUPTED)
    return result.get("code", 1)


# Options that may be given more than once (each time adds a value); any other given twice is refused.
REPEATABLE = ("--set", "--objective", "--param", "--bounds", "--quiet")


def _check_repeats(argv: list[str]) -> None:
    """A single-valued option given twice is a mistake (click would keep the last silently): one line."""
    command = next((t for t in argv if t == "accelerations"), None)
    repeatable = REPEATABLE + (("--gear",) if command == "accelerations" else ())
    seen = set()
    for token in argv:
        if token == "--":
            break
        name = token.split("=", 1)[0]
        if not name.startswith("--"):
            continue
        if name in seen and name not in repeatable:
            raise ParameterError(f"{name} is given twice: give it once")
        seen.add(name)


def _quiet_first(args: list[str]) -> list[str]:
    """`--quiet` is an option of jaxgear itself; given after the command it is moved before it (not past `--`)."""
    end = args.index("--") if "--" in args else len(args)
    if "--quiet" not in args[:end]:
        return args
    return ["--quiet"] + [a for i, a in enumerate(args) if not (a == "--quiet" and i < end)]


def _run(argv: list[str] | None) -> int:
    quiet_before = reporting.is_quiet()  # `--quiet` is this command's: main() called again in one process starts anew
    try:
        return _command(argv)
    finally:
        reporting.quiet(quiet_before)
        set_command_line(None)  # results made later in this process (Python calls) record their own program


def _command(argv: list[str] | None) -> int:
    try:
        args = list(sys.argv[1:] if argv is None else argv)
        _check_repeats(args)
        # the command's own task: it prints the summaries of its work at the end, and nothing when the command fails
        with reporting.Progress("jaxgear", summary_only=True) as command:
            code = app(args=_quiet_first(args), prog_name="jaxgear", standalone_mode=False)
            if code == EXIT_INTERRUPTED:  # click's answer to a KeyboardInterrupt in the command (a user's import)
                raise KeyboardInterrupt
            if code not in (None, 0):  # click returns an Exit's code here: the command's own line says what failed
                command.inner.clear()
    except typer.Exit as e:
        return e.exit_code
    except (Abort, KeyboardInterrupt):
        print(f"error: interrupted (Ctrl-C); {_kept()}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (OutputError, WaitError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_UNWRITTEN
    except TyperException as e:
        print(f"error: {e.format_message()}", file=sys.stderr)
        return EXIT_USAGE
    except ParameterError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as e:  # sys.exit() inside a user's model while a command runs: theirs
        from jaxgear.models.contract import user_error

        where = user_error(e)
        if where is None:
            raise
        print(f"error: in your model, {where}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as e:
        from jaxgear.models.contract import user_error

        where = user_error(e)  # raised inside the user's own model file: theirs, at its line
        if where is not None:
            print(f"error: in your model, {where}", file=sys.stderr)
            return EXIT_USAGE
        return _other_error(e)
    return code if isinstance(code, int) else 0


def _other_error(e: Exception) -> int:
    """Exit code and one line for an exception that is neither a refusal nor the user's model's."""
    if isinstance(e, ValueError):  # solver names and similar option values
        print(f"error: {e}".splitlines()[0], file=sys.stderr)
        return EXIT_USAGE
    if isinstance(e, OSError):
        print(f"error: {e.strerror or e}: {e.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_USAGE
    if os.environ.get("JAXGEAR_TRACEBACK"):  # a bug, not the user's mistake: still one line unless asked
        raise e
    from jaxgear.models.contract import first_line

    message = first_line(e)
    print(f"error: internal error {type(e).__name__}: {message} (please report it; JAXGEAR_TRACEBACK=1 shows "
          "the traceback)", file=sys.stderr)
    return 1

if __name__ == "__main__":
    sys.exit(main())
