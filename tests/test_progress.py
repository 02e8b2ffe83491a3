"""The progress helper: a live bar in a terminal, one summary line otherwise, silent when quiet; sweeps report
their points from the compiled program without changing a number."""

import io
import time

import numpy as np
import pytest

import jaxgear as jg
from jaxgear.cli import main


def test_the_live_bar_counts_points_rate_and_eta():
    from rich.console import Console

    from jaxgear.progress import Progress

    screen = io.StringIO()
    with Progress("map.nc", 100, console=Console(file=screen, force_terminal=True, width=160)) as bar:
        assert bar.live
        bar.skip(20)  # found stored: counted as done, not in the rate
        assert bar.rate() is None and bar.eta() is None
        time.sleep(0.05)
        bar.advance(30, "chunk 2/4")
        rate, eta = bar.rate(), bar.eta()
        assert bar.done == 50 and bar.computed == 30 and 0 < rate < 30 / 0.05
        assert abs(eta - 50 / rate) <= 0.05 * eta  # the 50 points left at the measured rate
        bar._display.refresh()
        drawn = screen.getvalue()
        assert "50/100" in drawn and "points/s" in drawn and "ETA" in drawn and "chunk 2/4" in drawn
    assert screen.getvalue().rstrip().splitlines()[-1].startswith("map.nc: 50/100 points in")


def test_without_a_terminal_only_a_summary_line_and_quiet_silences_it():
    from rich.console import Console

    from jaxgear import progress

    log = io.StringIO()
    console = Console(file=log, width=160)  # not a terminal: a log file, a pipe
    with progress.Progress("sweep", 10, console=console) as outer:
        assert not outer.live and not progress.live()
        outer.advance(4)
        with progress.Progress("chunk", 6, console=console) as inner:  # nested: no line of its own
            inner.advance(6)
        outer.advance(6)
    lines = log.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sweep: 10/10 points in") and "points/s" in lines[0]
    progress.quiet(True)
    try:
        with progress.Progress("sweep", 10, console=console) as bar:
            bar.advance(10)
    finally:
        progress.quiet(False)
    assert log.getvalue().splitlines() == lines
    with progress.Progress("sweep", 10, console=console, enabled=False) as bar:
        bar.advance(10)
    assert log.getvalue().splitlines() == lines


@pytest.mark.slow
def test_a_sweep_reports_its_points_live_and_its_numbers_do_not_change(monkeypatch):
    from rich.console import Console

    from jaxgear import progress

    screen = io.StringIO()
    ticks = []
    real_tick = progress.tick
    monkeypatch.setattr(progress, "tick", lambda count, *after: (ticks.append(int(count)), real_tick(count, *after)))
    real_init = progress.Progress.__init__

    def on_screen(self, *args, **kwargs):
        kwargs.setdefault("console", Console(file=screen, force_terminal=True, width=160))
        real_init(self, *args, **kwargs)

    model = jg.TwoSpeed(gear=2)
    rpm = np.array([3000.0, 5000.0, 7000.0])
    settings = dict(rpm=rpm, periods=6, transient=8)
    quiet = jg.bifurcation(model, sweep="both", **settings)
    monkeypatch.setattr(progress.Progress, "__init__", on_screen)
    shown = jg.bifurcation(model, sweep="both", progress=True, **settings)
    assert sum(ticks) == 6 and len(ticks) == 6  # one report per point of each chain, from inside the program
    for name, var in quiet.data_vars.items():
        np.testing.assert_array_equal(var.values, shown[name].values)
    assert "both sweep: 6/6 points in" in screen.getvalue()


def test_the_command_line_prints_a_summary_and_quiet_anywhere_silences_it(tmp_path, capsys):
    out = tmp_path / "g.nc"
    args = ["bifurcation", "--model", "gear_pair", "--param", "frequency", "--values", "0.5:1.5:3", "--periods", "4",
            "--out", str(out)]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("independent sweep: 3/3 points in"), err
    assert main([*args, "--overwrite", "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"jaxgear {jg.__version__}"


def test_abandon_clears_the_live_rows_and_shows_the_cursor():
    from rich.console import Console

    from jaxgear import progress

    screen = io.StringIO()
    console = Console(file=screen, force_terminal=True, width=60)
    with progress.Progress("a long label of a map file.nc", 10, console=console) as outer:
        with progress.Progress("an inner sweep with a long label", 5, console=console) as inner:
            inner.advance(2, note="a note that would not fit in sixty columns at all")
            progress._display.refresh()
            progress.abandon()  # what Ctrl-C does before the process ends
            drawn = screen.getvalue()
            assert drawn.endswith("\r\x1b[2K\x1b[1A\x1b[2K\x1b[?25h")  # two rows cleared, the cursor back
            outer.advance(1)


def test_a_quiet_command_leaves_the_process_as_it_was(tmp_path, capsys):
    from jaxgear import progress

    assert main(["--quiet", "--version"]) == 0 and not progress.is_quiet()  # --version exits before setting it
    assert main(["params", "--quiet"]) == 0 and not progress.is_quiet()
    capsys.readouterr()
