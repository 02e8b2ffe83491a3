"""Progress of long work on stderr, on `rich`: done of all, rate, ETA; one summary line at the end.

One helper for every long computation (sweeps, maps, Lyapunov curves, sensitivities,
optimisation, continuation):

* In a terminal (or a notebook) a live bar per task: label, bar, done/total, the rate and the
  ETA of the work computed since the start (work found already stored is counted as done but
  not in the rate, so a resumed run's ETA is honest), and a note (an optimiser's best J).
  Tasks nest (a map's chunks over a chunk's points): each shows its own line.
* Not in a terminal (a log, a pipe, CI): nothing while it runs, then one line when the
  outermost task ends: `label: done/total unit in T s (rate unit/s)`.
* `quiet()` (the command line's `--quiet`) or `enabled=False` silences it entirely; the Python
  API passes `progress=False` by default.
* A `summary_only` task (the `jaxgear` command's own) draws nothing and prints, when it ends
  without an error, the summaries of the tasks that ran inside it: a command that fails prints
  its one-line error and nothing else.

A compiled sweep reports its finished points through `tick` (a `jax.debug.callback` that the
sweep compiles in only when a live bar is showing: results are the same either way, and no
callback is compiled when nothing is shown).
"""

from __future__ import annotations

import threading
import time

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, ProgressColumn, SpinnerColumn, TextColumn, TimeElapsedColumn
from rich.progress import Progress as _Display
from rich.table import Column
from rich.text import Text

__all__ = ["Progress", "quiet", "is_quiet", "tick", "live", "abandon"]

_QUIET = False
_lock = threading.RLock()
_display: _Display | None = None
_open: list["Progress"] = []  # tasks now running, outermost first; compiled ticks go to the innermost


def quiet(flag: bool = True) -> None:
    """Silence (or restore) every progress display of this process: the `--quiet` option."""
    global _QUIET
    _QUIET = bool(flag)


def is_quiet() -> bool:
    return _QUIET


def live() -> bool:
    """Whether a live bar is showing now (a sweep then compiles its `tick` callback in)."""
    with _lock:
        return bool(_open) and _open[-1].live


def abandon() -> None:
    """Clear the live bars and show the cursor again, for a process about to end at once (Ctrl-C): the bars'
    own thread and locks are left alone (the work's thread may hold them), only the terminal is restored."""
    display = _display
    if display is None:
        return
    lines = max(1, len(display.tasks))
    out = display.console.file
    try:
        out.write("\r\x1b[2K" + "\x1b[1A\x1b[2K" * (lines - 1) + "\x1b[?25h")
        out.flush()
    except (OSError, ValueError):  # the terminal is gone: nothing to restore
        pass


def tick(count, *_after) -> None:
    """Host side of a compiled sweep's report: `count` more points done (the extra arguments only order the
    callback after the work it reports)."""
    with _lock:
        bar = _open[-1] if _open else None
    if bar is not None:
        bar.advance(int(count))


class _Rate(ProgressColumn):
    def render(self, task) -> Text:
        rate, unit = task.fields.get("rate"), task.fields.get("unit", "")
        return Text(f"{_number(rate)} {unit}/s" if rate else f"- {unit}/s", style="cyan")


class _Eta(ProgressColumn):
    def render(self, task) -> Text:
        eta = task.fields.get("eta")
        return Text("ETA ?" if eta is None else f"ETA {eta:.0f} s", style="magenta")


class Progress:
    """One task's progress (a context manager): `advance(n)` as work is done, `skip(n)` for work found done.

    `total` None shows a spinner with the elapsed time (work of unknown size: one simulation).
    `console` defaults to rich's console on stderr; a test may pass one writing to a buffer
    (`force_terminal=True` to see the live bar).
    """

    def __init__(self, label: str, total: int | None = None, unit: str = "points", *, enabled: bool = True,
                 console: Console | None = None, summary_only: bool = False):
        self.label, self.unit = label, unit
        self.total = None if total is None else int(total)
        self._enabled = bool(enabled)
        self.summary_only = bool(summary_only)
        self.inner: list[str] = []  # the summaries of the tasks that ended inside this one
        self.console = console if console is not None else Console(stderr=True)
        self.done = self.computed = 0
        self.text = ""
        self.task = None
        self.t0 = time.perf_counter()
        self._display = None

    @property
    def enabled(self) -> bool:
        """Shown at all: asked for, and the process not `quiet()` (read when used: `--quiet` may come later)."""
        return self._enabled and not _QUIET

    @property
    def live(self) -> bool:
        """A live bar is drawn: enabled, and the console is a terminal or a notebook."""
        return self.enabled and not self.summary_only and (self.console.is_terminal or self.console.is_jupyter)

    def __enter__(self) -> "Progress":
        global _display
        self.t0 = time.perf_counter()
        with _lock:
            _open.append(self)
            if self.live:
                if _display is None:
                    # one row per task, never wrapped (a narrow terminal cuts the label and the note instead),
                    # so the rows a Ctrl-C must clear are the tasks (`abandon`)
                    cut = dict(no_wrap=True, overflow="ellipsis")
                    _display = _Display(SpinnerColumn(), TextColumn("{task.description}", table_column=Column(
                                            ratio=2, min_width=8, **cut)),
                                        BarColumn(bar_width=16), MofNCompleteColumn(table_column=Column(**cut)),
                                        _Rate(table_column=Column(**cut)), _Eta(table_column=Column(**cut)),
                                        TimeElapsedColumn(table_column=Column(**cut)),
                                        TextColumn("{task.fields[note]}", table_column=Column(ratio=1, **cut)),
                                        console=self.console, transient=True, expand=True)
                    _display.start()
                self._display = _display
                self.task = _display.add_task(self.label, total=self.total, rate=None, eta=None, unit=self.unit,
                                              note="")
        return self

    def skip(self, n: int) -> None:
        """`n` units found already done (a resumed map's stored chunks): counted as done, not in the rate."""
        if n:
            with _lock:
                self.done += int(n)
            self._show()

    def advance(self, n: int = 1, note: str | None = None) -> None:
        """`n` more units computed; `note` replaces the short text shown after the bar."""
        with _lock:
            self.done += int(n)
            self.computed += int(n)
            if note is not None:
                self.text = note
        self._show()

    def note(self, text: str) -> None:
        """Replace the short text shown after the bar (and in the summary), e.g. 'best J = 0.31'."""
        with _lock:
            self.text = text
        self._show()

    def rate(self) -> float | None:
        elapsed = time.perf_counter() - self.t0
        return self.computed / elapsed if self.computed and elapsed > 0 else None

    def eta(self) -> float | None:
        rate = self.rate()
        return None if rate is None or self.total is None else max(0.0, (self.total - self.done) / rate)

    def summary(self) -> str:
        """The line printed when the outermost task ends."""
        elapsed = time.perf_counter() - self.t0
        if self.total is None and not self.done:
            return f"{self.label}: done in {elapsed:.1f} s" + (f"; {self.text}" if self.text else "")
        done = f"{self.done}/{self.total}" if self.total is not None else f"{self.done}"
        rate = self.rate()
        line = f"{self.label}: {done} {self.unit} in {elapsed:.1f} s"
        if self.computed != self.done:
            line += f" ({self.computed} computed, {self.done - self.computed} already stored)"
        if rate is not None and self.done:
            line += f", {_number(rate)} {self.unit}/s"
        return line + (f"; {self.text}" if self.text else "")

    def _show(self) -> None:
        if self.task is not None and self._display is not None:
            self._display.update(self.task, completed=self.done, rate=self.rate(), eta=self.eta(), note=self.text)

    def __exit__(self, kind, value, trace) -> None:
        global _display
        with _lock:
            if self in _open:
                _open.remove(self)
            if self.task is not None and self._display is not None:
                self._display.remove_task(self.task)
                if not self._display.tasks:
                    self._display.stop()
                    if _display is self._display:
                        _display = None
            self.task = None
            outer = next((bar for bar in reversed(_open) if bar.enabled), None)
            if outer is not None and self.enabled and kind is None:
                outer.inner.append("; ".join(self.inner) if self.summary_only else self.summary())
        if self.enabled and outer is None and kind is None:
            line = "; ".join(self.inner) if self.summary_only else self.summary()
            if line:
                self.console.print(line, highlight=False, markup=False, soft_wrap=True)


def _number(rate: float) -> str:
    return f"{rate:.0f}" if rate >= 100 else f"{rate:.3g}"
