"""Outer solar system (pytest-benchmark): geomint's symplectic methods against REBOUND, accuracy in extra_info.

    pytest tests/benchmarks/test_solar_peers_bench.py --benchmark-enable          # 10^4 years
    pytest tests/benchmarks/test_solar_peers_bench.py --benchmark-enable -m slow  # 10^5 years
    geomint peers --years 1e5                                                     # the README's table

One run of each setting of suites/harness/peers.py; REBOUND and heyoka cases skip with the reason when the
``peers`` extra is not installed.
"""

import numpy as np
import pytest

from suites.harness import peers

YEARS = [1e4, pytest.param(1e5, marks=pytest.mark.slow)]


def _record(benchmark, row):
    benchmark.extra_info.update({k: v for k, v in row.__dict__.items()})
    assert np.isfinite(row.final_rel_energy_error)


@pytest.mark.parametrize("years", YEARS, ids=["1e4yr", "1e5yr"])
@pytest.mark.parametrize(("name", "h"), [pytest.param(n, h, marks=pytest.mark.slow) if peers.implicit(n)
                                         else (n, h) for n, h in peers.GEOMINT], ids=lambda x: str(x))
def test_geomint(benchmark, name, h, years):
    peers.run_geomint(name, h, 10.0)  # compiles the step, so the timed run is warm
    row = benchmark.pedantic(peers.run_geomint, args=(name, h, years), rounds=1, iterations=1)
    _record(benchmark, row)
    assert row.final_rel_energy_error < 1e-3  # every setting resolves Jupiter


@pytest.mark.parametrize("years", YEARS, ids=["1e4yr", "1e5yr"])
@pytest.mark.parametrize(("method", "h"), peers.REBOUND, ids=lambda x: str(x))
def test_rebound(benchmark, method, h, years):
    if not peers.rebound_available():
        pytest.skip("REBOUND is not installed (pip install -e '.[peers]')")
    row = benchmark.pedantic(peers.run_rebound, args=(method, h, years), rounds=1, iterations=1)
    _record(benchmark, row)


@pytest.mark.parametrize("years", YEARS, ids=["1e4yr", "1e5yr"])
def test_heyoka(benchmark, years):
    if not peers.heyoka_available():
        pytest.skip("heyoka is not installed (pip install -e '.[peers]')")
    row = benchmark.pedantic(peers.run_heyoka, args=(years,), rounds=1, iterations=1)
    _record(benchmark, row)
