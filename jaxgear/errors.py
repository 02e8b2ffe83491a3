"""The errors the command line tells in one line: the user's mistake (`ParameterError`, exit 2) and a
distributed run's give-up (`WaitError`, exit 4).

Its own module, importing nothing, so that the command line can refuse a mistake before JAX is
loaded (`jaxgear --help`, a usage error: docs/performance.md, start-up).
"""

__all__ = ["ParameterError", "WaitError"]


class ParameterError(ValueError):
    """A user-supplied parameter is unknown, malformed or out of its allowed range."""


class WaitError(RuntimeError):
    """The other processes of a distributed run did not come within the timeout."""
