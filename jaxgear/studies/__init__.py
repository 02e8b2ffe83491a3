"""The studies every model runs through: `simulation`, `sweep` (bifurcation maps), `exponents` (Lyapunov),
`orbits` (shooting and continuation of periodic orbits), `objectives`, `sensitivity`, `optimise`, `shift`,
`accelerations`. Each is imported where it is used; the main functions are re-exported by `jaxgear`."""
