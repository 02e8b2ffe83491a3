"""`jaxgear describe`: a described drivetrain's degrees of freedom, modes, mesh frequencies and resonance speeds.

The NVH engineer's first view, before any simulation: the undamped natural frequencies of the
linearised train (mean mesh stiffness, contact kept, the rigid rotation left out) with each mode's
dominant bodies, the mesh frequencies at a speed, and every crossing of a mesh order with a mode
in a speed range (`jaxgear.drivetrain.modes`); the topology and the Campbell diagram as figures
(`jaxgear.drivetrain.figures`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from jaxgear.cli.options import ConfigOpt, OverwriteOpt, SetOpt, check_image, is_description, load_params
from jaxgear.io.files import check_outputs, lock
from jaxgear.errors import ParameterError

__all__ = ["describe_command"]


def _source(model: str) -> str:
    """The description `--model` names: a .toml file, a shipped gearbox, or `twospeed` (its shipped description)."""
    from jaxgear.drivetrain import SHIPPED

    if is_description(model) or model in SHIPPED:
        return model
    raise ParameterError(f"describe takes a drivetrain description: --model gearbox.toml or one of {', '.join(SHIPPED)} "
                         f"({model!r} is a model written in Python)")


def _range(text: Optional[str], rpm: float) -> tuple[float, float]:
    if text is None:
        return 0.1 * rpm, 2.0 * rpm
    parts = text.split(":")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise ParameterError(f"--rpm-range {text!r} is not A:B (two motor speeds, rev/min)") from None
    if not (0 < lo < hi < float("inf")):
        raise ParameterError(f"--rpm-range {text!r} is not allowed: need 0 < A < B (rev/min)")
    return lo, hi


def describe_command(
    model: str = typer.Option(..., "--model", help="A drivetrain description: gearbox.toml, or shipped: twospeed, "
                              "spur_pair, three_stage."),
    gear: Optional[int] = typer.Option(None, "--gear", help="Engaged position: the n-th [[engagement]] (default 1)."),
    rpm: float = typer.Option(3000.0, "--rpm", help="Motor speed of the mesh frequencies, rev/min."),
    rpm_range: Optional[str] = typer.Option(None, "--rpm-range", help="A:B motor speeds of the resonance speeds and "
                                            "the Campbell diagram (default 0.1 to 2 times --rpm)."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    out: Optional[Path] = typer.Option(None, "--out", help="JSON file: natural_frequencies_hz, mesh_frequencies_hz, "
                                       "modes, resonance_speeds."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure of the topology (bodies, couplings, meshes, "
                                        "supports)."),
    campbell: Optional[Path] = typer.Option(None, "--campbell", help="Figure of the Campbell diagram."),
    overwrite: bool = OverwriteOpt,
):
    """Degrees of freedom, natural frequencies with their dominant bodies, mesh frequencies and resonance speeds."""
    from jaxgear.drivetrain import figures, modes
    from jaxgear.drivetrain.model import model_class
    from jaxgear.io import write_json
    from jaxgear.models import as_model

    source = _source(model)
    check_image(plot)
    check_image(campbell)
    speeds = _range(rpm_range, rpm)
    cls = model_class(source)
    m = as_model(load_params(cls, config, set_), model=cls, gear=gear, rpm=rpm)
    dt = m.train()
    outputs = {"--out": out, "--plot": plot, "--campbell": campbell}
    inputs = [config] + ([Path(source)] if source.lower().endswith(".toml") else [])
    check_outputs(outputs, inputs, overwrite=overwrite, kinds={"--out": "json", "--plot": "figure",
                                                               "--campbell": "figure"})
    data = modes.summary(dt, rpm, speeds)
    data.update(m.options(), max_step_s=m.max_step(), steps_per_period=int(m.default_steps()))
    where = f" in {m.engagement}" if m.engagement else ""
    name = type(m).description.name
    typer.echo(f"{name}{where}: {len(dt.bodies)} bodies, {len(dt.couplings)} couplings, {len(dt.supports)} "
               f"supports, {len(dt.meshes)} meshes; {data['n_dof']} degrees of freedom")
    typer.echo("  " + " ".join(data["coordinates"]))
    typer.echo("undamped natural frequencies (mean mesh stiffness, contact kept, rigid rotation left out):")
    for k, mode in enumerate(data["modes"], 1):
        bodies = ", ".join(f"{b} {share:.0%}" for b, share in mode["bodies"])
        typer.echo(f"  {k:3d} {mode['frequency_hz']:12.2f} Hz   {bodies}")
    typer.echo(f"mesh frequencies at {rpm:g} rpm:")
    for mesh, f in zip(data["meshes"], data["mesh_frequencies_hz"]):
        typer.echo(f"  {mesh:<20} {f:12.2f} Hz")
    typer.echo(f"resonance speeds in {speeds[0]:g}-{speeds[1]:g} rpm (mesh order x mode):")
    for r in data["resonance_speeds"]:
        typer.echo(f"  {r['rpm']:10.1f} rpm  {r['mesh']} order {r['order']} meets {r['frequency_hz']:.2f} Hz")
    if not data["resonance_speeds"]:
        typer.echo("  none")
    typer.echo(f"integration: h_max {data['max_step_s'] * 1e6:.3g} us, {data['steps_per_period']} steps per period "
               f"at {rpm:g} rpm")
    with lock([p for p in outputs.values() if p is not None]):
        if out is not None:
            write_json(data, out)
            typer.echo(f"wrote {out}")
        attrs = {"model": name, "label": f"{name}{where}"}
        if plot is not None:
            figures.topology_figure(dt, plot, source=attrs, title=f"{name}{where}")
            typer.echo(f"wrote {plot}")
        if campbell is not None:
            figures.campbell_figure(dt, campbell, speeds, source=attrs)
            typer.echo(f"wrote {campbell}")
