"""Periodic orbits: shooting with Floquet multipliers (`shooting`), branches by pseudo-arclength
(`branch`), and the period-2N branch born at a period doubling (`switching`)."""

from jaxgear.studies.orbits.branch import LABELS, follow_branch, orbit_measures
from jaxgear.studies.orbits.shooting import Orbit, ShootingFailed, multipliers, period_map, settle, shoot
from jaxgear.studies.orbits.switching import doubled_orbit

__all__ = ["Orbit", "ShootingFailed", "settle", "shoot", "period_map", "multipliers", "follow_branch", "orbit_measures", "LABELS",
           "doubled_orbit"]
