"""The benchmark gate, the github-action-benchmark export and the static dashboard (suites/harness/bench.py,
suites/harness/dashboard.py), on synthetic pytest-benchmark files of the current and of the pre-schema layout."""

import copy
import json
import math
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import cli_error

from suites.harness import bench, cli, dashboard


def _bench_json(cases, datetime="2026-12-13T10:00:00", commit="abc1234", schema=True):
    benchmarks = []
    for suite, integrator, h, steps, median, accuracy in cases:
        extra = ({"schema": bench.SCHEMA, "suite": suite, "integrator": integrator, "h": h, "steps": steps,
                  "error_metric": "final_position_error", "accuracy": accuracy} if schema
                 else {"suite": suite, "integrator": integrator, "h": h, "steps": steps, **accuracy})
        benchmarks.append({"name": f"test_matrix[{suite}/{integrator}]", "fullname": f"x::{integrator}",
                           "stats": {"median": median, "min": median, "iqr": 0.0}, "extra_info": extra})
    return {"datetime": datetime, "commit_info": {"id": commit}, "benchmarks": benchmarks, "version": "5.3.1"}


BASE = [("kepler", "stormer-verlet", 0.05, 1000, 0.010, {"final_position_error": 1.4, "max_rel_energy_error": 2e-2}),
        ("kepler", "kahan-li-8", 0.2, 1000, 0.020, {"final_position_error": 7e-3, "max_rel_energy_error": 3e-16}),
        ("rigid_body", "lgvi-cayley", 0.1, 1000, 0.008, {"final_position_error": 0.12,
                                                         "max_orthogonality_error": 2e-15})]


def _write(tmp_path, name, data):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def _gate(tmp_path, new_cases, **kwargs):
    base = bench.load_run(_write(tmp_path, "base.json", _bench_json(BASE)))
    new = bench.load_run(_write(tmp_path, "new.json", _bench_json(new_cases, datetime="2026-12-14T10:00:00")))
    return bench.gate(base, new, **kwargs)


def test_unchanged_run_passes(tmp_path):
    assert _gate(tmp_path, BASE) == []


@pytest.mark.parametrize(("edit", "kind"), [
    (lambda c: c[1].__setitem__(4, 0.030), "slower"),  # +50% > 10%
    (lambda c: c[1][5].__setitem__("final_position_error", 7e-2), "less accurate"),  # 10x > 2x
    (lambda c: c[0][5].__setitem__("final_position_error", math.nan), "nan"),
    (lambda c: c[2][5].pop("max_orthogonality_error"), "missing metric"),
    (lambda c: c.pop(2), "missing case"),
], ids=["slower", "less-accurate", "nan", "missing-metric", "missing-case"])
def test_each_kind_of_regression_is_caught(tmp_path, edit, kind):
    new = [list(c) for c in copy.deepcopy(BASE)]
    edit(new)
    found = _gate(tmp_path, [tuple(c) for c in new])
    assert [r.kind for r in found] == [kind], found


def test_round_off_changes_are_not_regressions(tmp_path):
    new = [list(c) for c in copy.deepcopy(BASE)]
    new[1][5]["max_rel_energy_error"] = 9e-16  # 3x, but below the 1e-13 floor: round-off
    new[0][4] = 0.0105  # +5%
    assert _gate(tmp_path, [tuple(c) for c in new]) == []


def test_pre_schema_files_are_read_and_gated(tmp_path):
    old = bench.load_run(_write(tmp_path, "old.json", _bench_json(BASE, schema=False)))
    assert all("final_position_error" in c["accuracy"] for c in old["cases"].values())
    assert bench.gate(old, old) == []


def test_cli_gate_exit_codes_and_bad_tolerance(tmp_path, capsys):
    base = _write(tmp_path, "base.json", _bench_json(BASE))
    worse = [list(c) for c in copy.deepcopy(BASE)]
    worse[0][4] = 0.02
    new = _write(tmp_path, "new.json", _bench_json([tuple(c) for c in worse]))
    assert cli.main(["gate", str(base), str(base)]) == 0
    assert cli.main(["gate", str(base), str(new)]) == 1
    assert "slower" in capsys.readouterr().out
    assert cli.main(["gate", str(base), str(new), "--time-tolerance", "150%"]) == 0
    assert "--time-tolerance must look like '10%'" in cli_error(capsys, ["gate", str(base), str(new),
                                                                          "--time-tolerance", "fast"])
    assert "not a pytest-benchmark JSON" in cli_error(capsys, ["gate", str(_write(tmp_path, "x.json", {"a": 1})),
                                                               str(base)])


def test_export_gab_is_valid(tmp_path):
    out = tmp_path / "gab.json"
    assert cli.main(["export-gab", str(_write(tmp_path, "b.json", _bench_json(BASE))), "-o", str(out)]) == 0
    entries = json.loads(out.read_text())
    bench.validate_gab(entries)
    names = {e["name"] for e in entries}
    assert "kepler/kahan-li-8/h=0.2/steps=1000 median time" in names
    assert "kepler/kahan-li-8/h=0.2/steps=1000 final_position_error" in names
    with pytest.raises(ValueError, match="entry 0"):
        bench.validate_gab([{"name": "x", "value": 1.0}])


def _render(page: Path, tmp_path: Path) -> str:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("no headless Chromium here (Debian: apt-get install chromium); the page is built but not rendered")
    shot = tmp_path / "screenshot.png"
    run = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr",
                          "--v=0", f"--screenshot={shot}", "--window-size=1200,3000", page.as_uri()],
                         check=False, capture_output=True, text=True, timeout=120)
    assert shot.exists() and shot.stat().st_size > 10_000, run.stderr[-2000:]
    return run.stderr


@pytest.mark.parametrize("runs", [1, 3])
def test_dashboard_builds_and_renders(tmp_path, runs):
    files = []
    for k in range(runs):
        cases = [(s, i, h, n, m * (1 + 0.1 * k), a) for s, i, h, n, m, a in BASE]
        files.append(_write(tmp_path, f"run{k}.json", _bench_json(cases, datetime=f"2026-12-1{k}T10:00:00",
                                                                  commit=f"c{k}")))
    study = {"suite": "kepler", "integrator": "sprk-gauss-2", "vary": "h",
             "points": [{"h": 0.1 / 2**k, "error": 1e-3 / 16**k} for k in range(4)]}
    page = dashboard.build(files, tmp_path / "site", [_write(tmp_path, "study.json", study)])
    text = page.read_text()
    assert "<h2>kepler</h2>" in text and "<h2>rigid_body</h2>" in text
    for src in [part.split('"')[0] for part in text.split('src="')[1:]]:
        assert (page.parent / src).exists(), src  # every plot the page shows was written
    assert ("trend_kepler.png" in text) == (runs > 1)
    stderr = _render(page, tmp_path)
    assert "CONSOLE" not in stderr, stderr  # no console messages: the page has no script and no error
