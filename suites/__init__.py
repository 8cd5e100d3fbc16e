"""geomint's standardized suites: problem + initial data + independent reference + metrics.

Suite definitions (one module per suite, or per pair of closely related suites) export a
:class:`~suites.base.SuiteSpec`; :func:`spec` imports the one asked for, so listing the names costs no
import of JAX.  The harness (runner, logs, viewer, benchmarks, dashboard, studies, the command line)
lives in ``suites.harness`` and imports the definitions, never the other way round.
"""

from __future__ import annotations

from importlib import import_module

# name -> "module:attribute" of its SuiteSpec
_SPECS = {
    "kepler": "suites.kepler:SPEC",
    "rigid_body": "suites.rigid_body:SPEC",
    "pendulum3d": "suites.pendulum3d:SPEC",
    "pendulum3d_regular": "suites.pendulum3d:REGULAR",
    "solar_inner": "suites.solar_system:INNER",
    "solar_outer": "suites.solar_system:OUTER",
    "nonsqueezing": "suites.nonsqueezing:SPEC",
    "uncertainty_kepler": "suites.uncertainty_kepler:SPEC",
    "uncertainty_so3": "suites.uncertainty_so3:SPEC",
}


def names() -> list[str]:
    """The registered suite names."""
    return list(_SPECS)


def spec(name: str):
    """The SuiteSpec registered under ``name``; KeyError naming the known ones."""
    if name not in _SPECS:
        raise KeyError(f"unknown suite {name!r}; known: {', '.join(sorted(_SPECS))}")
    module, _, attribute = _SPECS[name].partition(":")
    return getattr(import_module(module), attribute)


__all__ = ["names", "spec"]
