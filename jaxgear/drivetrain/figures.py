"""The engineer's first two views of a described drivetrain: its topology, and its Campbell diagram.

Both follow `jaxgear.plot`'s conventions: the colour-blind-safe `petroff10` cycle, axes that name
their quantity and unit, the version and the command line in the file's metadata and a caption
at the bottom (`plot.save_figure`).

* `topology_figure`: every body a node (a gear drawn as a circle of its base radius, scaled; any
  other body as a box), couplings as springs along a shaft, meshes as a pair of contact lines
  between gears, supports as ground marks with their axes, locks dashed, the motor and the load
  named. Bodies are placed by the power path: a coupling continues a shaft to the right, a mesh
  steps to the next shaft.
* `campbell_figure`: the undamped natural frequencies (horizontal, each named by its dominant
  body) against the mesh orders h f_hj(N) = h z_pj |rho_pj| N / 60 over a motor-speed range, every
  crossing marked and listed as a resonance speed (`modes.resonance_speeds`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxgear.drivetrain import assembly, modes
from jaxgear.drivetrain.components import GROUND, Drivetrain

__all__ = ["topology_figure", "campbell_figure", "placement"]


def placement(dt: Drivetrain) -> dict[str, tuple[float, float]]:
    """(x, y) of every body: breadth first from the motor, a coupling or lock one step right on the same shaft
    line, a mesh one shaft line down (up for a second mesh at the same body) at the same x."""
    links: dict[str, list[tuple[str, str]]] = {b.name: [] for b in dt.bodies}
    for c in dt.couplings:
        if c.b == GROUND:
            continue
        links[c.a].append((c.b, "shaft"))
        links[c.b].append((c.a, "shaft"))
    for s in dt.supports:  # a planet's pin: its carrier beside it, as a shaft would place it
        if s.carrier is not None:
            links[s.body].append((s.carrier, "shaft"))
            links[s.carrier].append((s.body, "shaft"))
    for lock in dt.locks:
        links[lock.a].append((lock.b, "shaft"))
        links[lock.b].append((lock.a, "shaft"))
    for m in dt.meshes:
        links[m.pinion].append((m.gear, "mesh"))
        links[m.gear].append((m.pinion, "mesh"))
    where = {dt.motor: (0.0, 0.0)}
    order = [dt.motor]
    taken = {(0.0, 0.0)}
    for name in order:
        x, y = where[name]
        for other, kind in links[name]:
            if other in where:
                continue
            step = (1.0, 0.0) if kind == "shaft" else (0.0, -1.6)
            spot = (x + step[0], y + step[1])
            while any(abs(spot[0] - u) < 0.7 and abs(spot[1] - v) < 0.7 for u, v in taken):
                # a branch: the next free place down the column (or along the row)
                spot = (spot[0], spot[1] - 1.6) if kind == "shaft" else (spot[0] + 0.8, spot[1])
            where[other] = spot
            taken.add(spot)
            order.append(other)
    for k, b in enumerate(b for b in dt.bodies if b.name not in where):  # not reached (cannot be: described trains are connected)
        where[b.name] = (float(k), 1.0)
    return where


def _radii(dt: Drivetrain) -> dict[str, float]:
    r: dict[str, float] = {}
    for m in dt.meshes:
        r.setdefault(m.pinion, float(m.pinion_radius))
        r.setdefault(m.gear, float(m.gear_radius))
    return r


def topology_figure(dt: Drivetrain, path: str | Path, *, source=None, title: str | None = None) -> Path:
    """Draw `dt` (an engaged train or a whole description) as bodies, couplings, meshes and supports into `path`."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    from jaxgear import plot

    where = placement(dt)
    radii = _radii(dt)
    scale = 0.32 / max(radii.values()) if radii else 1.0
    colours = plot.COLOURS
    with plt.style.context(plot.STYLE):
        xs = [p[0] for p in where.values()]
        ys = [p[1] for p in where.values()]
        width = max(6.0, 1.9 * (max(xs) - min(xs) + 2))
        height = max(3.5, 1.3 * (max(ys) - min(ys) + 2))
        fig, ax = plt.subplots(figsize=(width, height), layout="constrained")
        parallel: dict[tuple[str, str], list] = {}
        for c in dt.couplings:  # couplings between the same bodies add: one spring, one label
            parallel.setdefault(tuple(sorted((c.a, c.b))), []).append(c)
        for group in parallel.values():
            c = group[0]
            x0, y0 = where[c.a]
            x1, y1 = where[c.b] if c.b != GROUND else (x0 + 0.55, y0 + 0.55)  # a torsional mount to the housing
            if c.b == GROUND:
                ax.plot([x1 - 0.12, x1 + 0.12], [y1, y1], color="k", lw=1.5)
            t = np.linspace(0, 1, 60)
            zig = 0.06 * np.sign(np.sin(2 * np.pi * 6 * t)) * (t > 0.25) * (t < 0.75)
            dx, dy = x1 - x0, y1 - y0
            norm = max(np.hypot(dx, dy), 1e-9)
            ax.plot(x0 + t * dx - zig * dy / norm, y0 + t * dy + zig * dx / norm, color=colours[0], lw=1.4, zorder=1)
            k = sum(float(g.stiffness) for g in group)
            ax.annotate(f"{' + '.join(g.name for g in group)}\n{k:.3g} N m/rad", ((x0 + x1) / 2, (y0 + y1) / 2 - 0.12),
                        ha="center", va="top", fontsize=7, color=colours[0])
        for lock in dt.locks:
            (x0, y0), (x1, y1) = where[lock.a], where[lock.b]
            ax.plot([x0, x1], [y0, y1], ls="--", color="0.3", lw=1.2, zorder=1)
        alike: dict[str, list] = {}  # meshes of one kind (a planetary stage's) share one label
        for m in dt.meshes:
            (x0, y0), (x1, y1) = where[m.pinion], where[m.gear]
            for off in (-0.03, 0.03):
                ax.plot([x0 + off, x1 + off], [y0, y1], color=colours[2], lw=2.0, zorder=1)
            kind = "spur" if float(m.helix_angle) == 0 else f"helical {np.degrees(float(m.helix_angle)):.3g} deg"
            text = (f"{m.pinion_teeth}/{m.gear_teeth}, {kind}{', internal' if m.internal else ''}\nk0 "
                    f"{float(m.stiffness):.3g} N/m, s {float(m.backlash) * 1e6:.3g} um")
            alike.setdefault(text, []).append(((x0 + x1) / 2 + 0.08, (y0 + y1) / 2, m.name))
        for text, group in alike.items():
            x, y, _ = group[0]
            names = group[0][2] if len(group) == 1 else f"{group[0][2]} .. {group[-1][2]} ({len(group)})"
            ax.annotate(f"{names}: {text}", (x, y), ha="left", va="center", fontsize=7, color=colours[2])
        for b in dt.bodies:
            x, y = where[b.name]
            if b.name in radii:
                ax.add_patch(Circle((x, y), max(radii[b.name] * scale, 0.06), fc="white", ec="k", lw=1.2, zorder=2))
            else:
                ax.add_patch(Rectangle((x - 0.14, y - 0.1), 0.28, 0.2, fc="0.92", ec="k", lw=1.2, zorder=2))
            role = " (motor)" if b.name == dt.motor else " (load)" if b.name == dt.load else ""
            top = max(radii.get(b.name, 0.0) * scale, 0.1)
            ax.annotate(f"{b.name}{role}\n{float(b.inertia):.3g} kg m^2", (x, y + top + 0.05), ha="center",
                        va="bottom", fontsize=7, zorder=3)
        for s in dt.supports:  # a ground mark to the left of its body; a pin: a dotted line to its carrier
            x, y = where[s.body]
            if s.carrier is not None:
                cx, cy = where[s.carrier]
                ax.plot([x, cx], [y, cy], ls=":", color=colours[4], lw=1.2, zorder=1)
                pins = [p for p in dt.supports if p.carrier == s.carrier]
                if s is pins[0]:  # one label for a carrier's pins
                    names = s.name if len(pins) == 1 else f"{pins[0].name} .. {pins[-1].name} ({len(pins)})"
                    ax.annotate(f"{names}: pins on {s.carrier} ({dt.body(s.body).axes})\n"
                                f"{float(np.diag(np.asarray(s.stiffness)).max()):.3g} N/m", (cx + 0.25, cy + 0.2),
                                ha="left", va="bottom", fontsize=6.5, color=colours[4])
                continue
            r = max(radii.get(s.body, 0.0) * scale, 0.06)
            gx, gy = x - 0.7 * r - 0.25, y - 0.7 * r - 0.25  # to the lower left, clear of shafts and meshes
            ax.plot([gx - 0.12, gx + 0.12], [gy, gy], color="k", lw=1.5)
            for k in range(5):
                ax.plot([gx - 0.12 + 0.06 * k, gx - 0.16 + 0.06 * k], [gy, gy - 0.05], color="k", lw=0.8)
            ax.plot([gx, x - 0.7 * r], [gy, y - 0.7 * r], color=colours[4], lw=1.0)
            diag = np.diag(np.asarray(s.stiffness))
            axes = dt.body(s.body).axes
            ax.annotate(f"{s.name} ({axes})\n{float(diag.max()):.3g} N/m", (gx, gy - 0.08), ha="center",
                        va="top", fontsize=6.5, color=colours[4])
        ax.set_xlim(min(xs) - 1.0, max(xs) + 1.4)
        ax.set_ylim(min(ys) - 1.1, max(ys) + 0.9)
        ax.set_aspect("equal")
        ax.axis("off")
        lay = assembly.Layout(dt)
        ax.set_title(f"jaxgear drivetrain {title or dt.name}: {len(dt.bodies)} bodies, {lay.n} degrees of freedom, "
                     f"{len(dt.meshes)} meshes")
        return plot.save_figure(fig, path, source)


def campbell_figure(dt: Drivetrain, path: str | Path, rpm_range: tuple[float, float], *, orders=(1, 2, 3),
                    max_frequency: float | None = None, source=None) -> Path:
    """The Campbell diagram of `dt` over motor speeds `rpm_range` (rev/min): modes against mesh orders, crossings marked."""
    import matplotlib.pyplot as plt

    from jaxgear import plot

    lo, hi = sorted(float(r) for r in rpm_range)
    modes_ = modes.natural_frequencies(dt)
    crossings = modes.resonance_speeds(dt, (lo, hi), orders)
    per_rpm = dict(modes.mesh_orders(dt))
    top = max_frequency or 1.15 * max(h * per_rpm[m] * hi for m in per_rpm for h in orders)
    N = np.linspace(lo, hi, 200)
    with plt.style.context(plot.STYLE):
        fig, ax = plt.subplots(figsize=(9, 6), layout="constrained")
        last = -np.inf
        for mode in modes_:
            f = mode["frequency_hz"]
            if f <= top:
                ax.axhline(f, color="0.6", lw=0.8, zorder=1)
                if f - last < 0.02 * top:  # a label per line only where they do not overlap
                    continue
                last = f
                ax.annotate(f"{f:.4g} Hz {mode['bodies'][0][0]}", (hi, f), xytext=(3, 0), textcoords="offset points",
                            va="center", fontsize=7, color="0.3", annotation_clip=False)
        styles = ("-", "--", ":", "-.")
        for k, (names, rate) in enumerate(per_rpm.items()):
            for j, h in enumerate(orders):
                ax.plot(N, h * rate * N, color=plot.COLOURS[k % len(plot.COLOURS)],
                        ls=styles[j % len(styles)], lw=1.3, label=f"{names}, order {h}")
        shown = [c for c in crossings if c["frequency_hz"] <= top]
        if shown:
            ax.plot([c["rpm"] for c in shown], [c["frequency_hz"] for c in shown], "o", ms=5, mfc="white", mec="k",
                    zorder=3, label=f"resonance speeds ({len(shown)})")
        ax.set(xlim=(lo, hi), ylim=(0, top), xlabel=plot.label("motor speed", "rev/min"),
               ylabel=plot.label("frequency", "Hz"),
               title=f"jaxgear Campbell diagram of {dt.name}: natural frequencies against mesh orders")
        ax.legend(fontsize=7, loc="upper left", ncols=max(1, len(per_rpm)))
        return plot.save_figure(fig, path, source)
