"""Plug-ins: an outside package (tests/plugin_example, installed into a temporary folder by pip) adds an
integrator and a suite through entry points; they list, run, converge, log, replay bit for bit and enter the
benchmark matrix.  And the in-process registration decorator."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import integrators
from suites.harness import bench_matrix

EXAMPLE = Path(__file__).parent / "plugin_example"


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory):
    target = tmp_path_factory.mktemp("plugin")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--target",
                    str(target), str(EXAMPLE)], check=True, capture_output=True, timeout=300)
    return target


def _run(argv, cwd, plugin_path=None):
    # neither this run's PYTHONPATH nor its xdist worker variables (pytest-benchmark turns itself off in a worker)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH" and not k.startswith("PYTEST_")}
    if plugin_path is not None:
        env["PYTHONPATH"] = str(plugin_path)
    return subprocess.run([sys.executable, *argv], env=env, cwd=cwd, capture_output=True, text=True, timeout=600,
                          check=False)


def _geomint(args, cwd, plugin_path=None):
    return _run(["-m", "suites.harness.cli", *args], cwd, plugin_path)


def test_the_plugin_is_listed(plugin_path, tmp_path):
    done = _geomint(["list", "--json"], tmp_path, plugin_path)
    assert done.returncode == 0, done.stderr
    listing = json.loads(done.stdout)
    (euler,) = [row for row in listing["integrators"] if row["name"] == "symplectic-euler"]
    assert euler["order"] == 1 and euler["symplectic"] and not euler["implicit"]
    (suite,) = [s for s in listing["suites"] if s["name"] == "harmonic_oscillator"]
    assert suite["params"]["omega"]["default"] == 1.0


def test_the_plugin_runs_logs_and_replays_bit_for_bit(plugin_path, tmp_path):
    done = _geomint(["run", "harmonic_oscillator", "--integrator", "symplectic-euler", "--log", "logs", "--json",
                     "run.json"], tmp_path, plugin_path)
    assert done.returncode == 0, done.stderr
    (row,) = json.loads((tmp_path / "run.json").read_text())["results"]
    assert row["error"] is None
    info = json.loads(_geomint(["inspect", row["log"], "--json"], tmp_path, plugin_path).stdout)
    assert json.loads(info["run"]["plugins"]) == {"integrator": "geomint-example-plugin 0.1.0",
                                                  "suite": "geomint-example-plugin 0.1.0"}
    replay = _geomint(["replay", row["log"]], tmp_path, plugin_path)
    assert replay.returncode == 0 and "bit-identical" in replay.stdout, replay.stdout + replay.stderr
    missing = _geomint(["replay", row["log"]], tmp_path)  # the plug-in not installed
    assert missing.returncode == 2
    assert "the run used plug-ins (integrator from geomint-example-plugin 0.1.0; suite from" in missing.stderr


def test_the_plugins_integrator_has_order_one(plugin_path, tmp_path):
    done = _geomint(["converge", "harmonic_oscillator", "--integrator", "symplectic-euler", "--vary", "h", "--json",
                     "h.json", "--no-log"], tmp_path, plugin_path)
    assert done.returncode == 0, done.stderr
    fit = json.loads((tmp_path / "h.json").read_text())["fit"]
    assert abs(fit["value"] - 1) < 0.35 and fit["expected"] == 1


def test_the_plugins_case_enters_the_benchmark_matrix(plugin_path, tmp_path):
    done = _run(["-m", "pytest", bench_matrix.__file__, "-c", os.devnull, "-p", "no:cacheprovider", "-q",
                 "--benchmark-enable", "--benchmark-json=bench.json", "-k", "harmonic_oscillator"], tmp_path,
                plugin_path)
    assert done.returncode == 0, done.stdout[-2000:]
    (case,) = json.loads((tmp_path / "bench.json").read_text())["benchmarks"]
    assert case["extra_info"]["suite"] == "harmonic_oscillator" and case["extra_info"]["integrator"] == "symplectic-euler"


def test_register_adds_a_method_and_refuses_a_taken_name():
    @integrators.register("test-verlet-again")
    def make(**options):
        return integrators.get("stormer-verlet", **options)

    try:
        assert integrators.get("test-verlet-again") == integrators.get("stormer-verlet")
        with pytest.raises(ValueError, match="'stormer-verlet' is taken"):
            integrators.register("stormer-verlet")(make)
        with pytest.raises(ValueError, match="'sprk-gauss-9' is taken"):  # a family member's name
            integrators.register("sprk-gauss-9")(make)
    finally:
        del integrators.REGISTRY["test-verlet-again"]
