"""Periodic orbits: shooting with Floquet multipliers (`shooting`), branches by pseudo-arclength (`branch`)."""

from jaxgear.studies.orbits.branch import LABELS, follow_branch, orbit_measures
from jaxgear.studies.orbits.shooting import Orbit, ShootingFailed, multipliers, period_map, settle, shoot

__all__ = ["Orbit", "ShootingFailed", "settle", "shoot", "period_map", "multipliers", "follow_branch", "orbit_measures", "LABELS"]
