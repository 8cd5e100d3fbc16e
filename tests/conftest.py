import jax
import numpy as np
import pytest

import integrators
from integrators.integrate import clear_compiled
from suites import kepler


def methods_for(suite, exclude=()):
    """Registered names whose method takes one of the suite's formulations (aliases excluded)."""
    return [name for name in integrators.REGISTRY
            if name not in exclude and any(isinstance(p, integrators.get(name).problem_types) for p in suite.problems)]


# rk4-so3 is RK4 under its SO(3) name; on vector-space suites it would only repeat rk4.
KEPLER_METHODS = methods_for(kepler.make(), exclude=("rk4-so3",))


def one_per_family(names):
    """The first listed member of each family, and every name outside the families (CI time)."""
    seen, out = set(), []
    for name in names:
        member = integrators.registry.family_of(name)
        if member is None or member[0].name not in seen:
            out.append(name)
            if member is not None:
                seen.add(member[0].name)
    return out


@pytest.fixture(autouse=True, scope="module")
def _release_compiled():
    """Free compiled executables after each test module: the whole run compiles hundreds, and
    each holds ~1000 memory maps (vm.max_map_count is 65530)."""
    yield
    clear_compiled()


@pytest.fixture(scope="session")
def kepler_suite():
    """Kepler at the seed's setting: e = 0.6, h = 2.0, 100 steps."""
    return kepler.make()


def cli_error(capsys, argv) -> str:
    """The one-line message of a geomint command that must refuse its input (exit code 2, nothing on stdout)."""
    from suites.harness import cli

    capsys.readouterr()
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    assert code == 2, (code, captured.err)
    message = captured.err.strip()
    assert message.startswith("geomint: ") and "\n" not in message and "Traceback" not in message, captured.err
    return message


@pytest.fixture(scope="session")
def pendulum3d_ensemble():
    """``make(n)``: the 3D pendulum ensemble of the LGVI benchmarks, (R0, Pi0) of n members
    (R0 = exp(0.5 xi), Pi0 = 0.3 eta, xi and eta standard normal, seed 0)."""
    def make(n):
        rng = np.random.default_rng(0)
        R0 = np.asarray(jax.vmap(integrators.so3.exp)(0.5 * rng.standard_normal((n, 3))))
        return R0, rng.standard_normal((n, 3)) * 0.3
    return make
