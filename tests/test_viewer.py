"""Rerun reads our logs: values through Rerun's own MCAP reader, and a real headless viewer.

The viewer test needs Mesa's software Vulkan driver (Debian package
mesa-vulkan-drivers, installed by .ci/run); where it is missing the test is
skipped with that reason, never silently (pytest -rs prints it).
"""

import contextlib
import os
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

rr = pytest.importorskip("rerun", reason="rerun-sdk (the 'viewer' extra) is not installed")

from suites import kepler, solar_system
from suites.harness import log_mcap, runner, viewer


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    result = runner.run_one(kepler.make(), "sprk-gauss-2", 0.1, 200, log_dir=tmp_path_factory.mktemp("logs"))
    rrd, rbl = viewer.convert(result.log_path)
    return result, rrd, rbl


def _column(store, entity, component):
    col = f"{entity}:{component}"
    table = store.reader(index=viewer.TIMELINE, contents=entity).select(viewer.TIMELINE, col).to_arrow_table()
    table = table.filter(pc.is_valid(table[col])).sort_by(viewer.TIMELINE)
    return table[viewer.TIMELINE].combine_chunks().cast(pa.int64()).to_numpy(), table[col].combine_chunks()


@pytest.mark.parametrize("source", ["mcap", "rrd"])
def test_rerun_decodes_the_log(logged, source):
    result, rrd, _ = logged
    if source == "mcap":
        store = rr.chunk.McapReader(str(result.log_path), timeline_type="duration_ns").stream().collect()
    else:
        store = rr.chunk.RrdReader(str(rrd)).stream().collect()
    traj, prefix = result.trajectory, "/kepler/sprk-gauss-2"
    t_ns = np.round(traj.times * 1e9).astype(np.int64)

    t, translations = _column(store, f"{prefix}/pose", "Transform3D:translation")
    xyz = np.asarray(translations.flatten().flatten().to_numpy()).reshape(-1, 3)
    np.testing.assert_array_equal(t, t_ns)
    np.testing.assert_allclose(xyz[:, :2], traj.q, rtol=0, atol=np.abs(traj.q).max() * 2.0**-23)  # float32
    assert np.all(xyz[:, 2] == 0)

    entity = f"{prefix}/invariants/position"
    t, scalars = _column(store, entity, "Scalars:scalars")
    names = _column(store, entity, "SeriesLines:names")[1][0].values.to_pylist()
    values = np.asarray(scalars.flatten().to_numpy()).reshape(len(t), len(names))
    np.testing.assert_array_equal(t, t_ns)
    assert names == list(result.per_step)
    for i, name in enumerate(names):
        np.testing.assert_array_equal(values[:, i], result.per_step[name])  # exact float64

    _, blocks = _column(store, f"{prefix}/state", "geomint_msgs.msg.StateBlock:message")  # Rerun lists the blocks
    fields = blocks.flatten()
    np.testing.assert_array_equal(fields.field("first_step").to_numpy(), [0, 1])  # the initial state, then 200
    np.testing.assert_array_equal(fields.field("count").to_numpy(), [1, 200])
    np.testing.assert_array_equal(fields.field("q").flatten().to_numpy().reshape(-1, 2), traj.q)


CYAN = np.array([0, 255, 255], dtype=np.uint8)


@pytest.fixture(scope="module")
def points_logged(tmp_path_factory):
    """A small log with a coloured point cloud ``samples`` (5 points, then 300 cyan ones) and an uncoloured
    ``plain``."""
    from suites.harness import log_mcap

    path = tmp_path_factory.mktemp("points") / "points.mcap"
    rng = np.random.default_rng(5)
    clouds = [(0.0, rng.standard_normal((5, 3)), rng.integers(0, 256, (5, 3), dtype=np.uint8)),
              (0.5, rng.uniform(-0.3, 0.3, (300, 3)), np.tile(CYAN, (300, 1)))]
    with log_mcap.RunLog(path, suite="s", integrator="i", run={}, q_size=2, p_size=2, invariant_names=["e"],
                         point_clouds=("samples", "plain")) as log:
        log.write_states(0, 0.5, np.ones((2, 2)), np.ones((2, 2)))
        log.write_display(np.arange(2), np.array([0.0, 0.5]), np.ones((2, 2)), np.ones((2, 2)), {"e": np.zeros(2)})
        for step, (t, xyz, rgb) in enumerate(clouds):
            log.write_points("samples", t, xyz, rgb, step)
        log.write_points("plain", 0.5, np.ones((2, 3)))
    rrd, rbl = viewer.convert(path)
    return clouds, rrd, rbl


def test_rerun_sees_the_point_clouds_with_their_colours(points_logged):
    clouds, rrd, rbl = points_logged
    store = rr.chunk.RrdReader(str(rrd)).stream().collect()
    entity = "/s/i/samples"  # the topic's path
    t, positions = _column(store, entity, "Points3D:positions")
    _, colors = _column(store, entity, "Points3D:colors")
    np.testing.assert_array_equal(t, [0, 500_000_000])
    for k, (_, xyz, rgb) in enumerate(clouds):
        np.testing.assert_array_equal(np.asarray(positions[k].values.flatten().to_numpy()).reshape(-1, 3),
                                      xyz.astype(np.float32))
        packed = np.asarray(colors[k].values.to_numpy(), dtype=np.uint32)  # Rgba32: 0xRRGGBBAA
        np.testing.assert_array_equal(np.stack([packed >> 24, packed >> 16 & 255, packed >> 8 & 255], axis=1), rgb)
        assert np.all(packed & 255 == 255)
    assert len(_column(store, "/s/i/plain", "Points3D:positions")[0]) == 1
    assert "/s/i/plain:Points3D:colors" not in {c.name for c in store.schema().component_columns()}

    (entry,) = rr.chunk.RrdReader(str(rbl)).blueprints()
    blueprint = rr.chunk.RrdReader(str(rbl)).stream(store=entry).collect()
    queries = []
    for column in blueprint.schema().component_columns():
        if column.component == "ViewContents:query":
            table = blueprint.reader(index="blueprint", contents=column.entity_path).to_arrow_table()
            queries += table[f"{column.entity_path}:ViewContents:query"].to_pylist()
    assert ["/s/i/pose", "/s/i/samples", "/s/i/plain"] in queries  # the 3D view shows the clouds


def test_headless_viewer_draws_the_point_colours(points_logged, tmp_path):
    from PIL import Image

    _, rrd, rbl = points_logged
    with _headless_viewer(rrd, rbl, {"orbit"}) as client:
        client.set_time(viewer.TIMELINE, duration=0.5, play_state="paused")
        time.sleep(2.0)
        (orbit,) = [v for v in client.get_state().views if v.name == "orbit"]
        png = tmp_path / "orbit.png"
        client.save_screenshot(str(png.resolve()), view_id=orbit.view_id)
    pixels = np.asarray(Image.open(png).convert("RGB")).reshape(-1, 3).astype(int)
    cyan = (pixels[:, 0] < 60) & (pixels[:, 1] > 190) & (pixels[:, 2] > 190)
    assert cyan.sum() > 100, f"the cyan points are not drawn in {png}"  # no other part of the view is cyan


def test_view_rrd_writes_recording_and_blueprint(logged, tmp_path):
    from suites.harness import cli

    result, _, _ = logged
    out = tmp_path / "out.rrd"
    assert cli.main(["view", str(result.log_path), "--rrd", str(out)]) == 0
    assert out.stat().st_size > 0 and out.with_suffix(".rbl").stat().st_size > 0
    (entry,) = rr.chunk.RrdReader(str(out)).recordings()
    assert entry.application_id == viewer.application_id("kepler", "sprk-gauss-2")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _headless_viewer(rrd, rbl, views):
    """viewer.headless, skipped (with the reason) where there is no software Vulkan driver."""
    if not viewer.MESA_ICD.exists():
        pytest.skip(f"Mesa's software Vulkan driver is not installed ({viewer.MESA_ICD} missing; apt-get install "
                    "mesa-vulkan-drivers)")
    with viewer.headless(rrd, rbl, views) as client:
        yield client


def test_headless_viewer_shows_the_orbit_and_every_invariant_plot(logged, tmp_path):
    result, rrd, rbl = logged
    expected = {"orbit", *result.per_step}
    with _headless_viewer(rrd, rbl, expected) as client:
        client.set_time(viewer.TIMELINE, duration=10.0, play_state="paused")
        time.sleep(4.0)  # let the plots settle their ranges before the picture
        png = tmp_path / "viewer.png"
        client.save_screenshot(str(png.resolve()))
        state = client.get_state()  # reports describe the last painted frame: read them after painting
    views = {v.name: v for v in state.views}
    assert views["orbit"].view_class == "3D" or "3D" in str(views["orbit"].view_class)
    for name in expected:
        assert not views[name].reports, (name, views[name].reports)
    for name in result.per_step:
        assert "TimeSeries" in str(views[name].view_class)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    print(f"viewer screenshot: {png}")


def test_stock_rerun_reads_the_log_on_a_simulation_time_timeline(logged, tmp_path):
    """`rerun mcap convert LOG --timeline-type duration` (the command the docs give for plain Rerun) puts the
    messages on a duration timeline equal to simulation time."""
    result, _, _ = logged
    out = tmp_path / "stock.rrd"
    subprocess.run([viewer.rerun_executable(), "mcap", "convert", str(result.log_path), "--timeline-type", "duration",
                    "-o", str(out)], check=True, capture_output=True, timeout=120)
    store = rr.chunk.RrdReader(str(out)).stream().collect()
    entity = "/kepler/sprk-gauss-2/pose"
    table = store.reader(index=viewer.TIMELINE, contents=entity).select(viewer.TIMELINE).to_arrow_table()
    assert pa.types.is_duration(table[viewer.TIMELINE].type)
    t, _ = _column(store, entity, "Transform3D:translation")
    np.testing.assert_array_equal(t, np.round(result.trajectory.times * 1e9).astype(np.int64))


def _listening(port: int) -> list[str]:
    """The local addresses (hex, /proc/net/tcp) of the sockets listening on ``port``."""
    rows = Path("/proc/net/tcp").read_text().splitlines()[1:] + Path("/proc/net/tcp6").read_text().splitlines()[1:]
    return [row.split()[1].split(":")[0] for row in rows if row.split()[3] == "0A" and
            int(row.split()[1].split(":")[1], 16) == port]


def test_the_web_viewer_serves_on_the_loopback_address_only(logged):
    _, rrd, rbl = logged
    web, grpc = _free_port(), _free_port()
    proc = subprocess.Popen([*viewer.viewer_command(rrd, rbl, web_port=web), "--port", str(grpc)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=viewer.viewer_env(),
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while True:
            assert proc.poll() is None and time.monotonic() < deadline, "the web viewer did not start"
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{web}", timeout=5) as page:
                    assert page.status == 200 and b"<html" in page.read(4096).lower()
                break
            except OSError:
                time.sleep(0.5)
        for port in (web, grpc):
            assert _listening(port) and set(_listening(port)) == {"0100007F"}, (port, _listening(port))
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(30)


def test_headless_viewer_draws_every_bodys_trail_on_a_solar_log(tmp_path):
    """The outer solar system over 50 years: the 3D view is scaled to the orbits (Neptune at 30 AU) and shows
    each body's trail of past positions up to the time cursor (a screenshot, to look at)."""
    result = runner.run_one(solar_system.make_outer(), "kahan-li-8", 200.0, 91, log_dir=tmp_path)
    rrd, rbl = viewer.convert(result.log_path)
    record = log_mcap.read_run(result.log_path)
    assert record.positions.shape == (92, 5, 3) and np.linalg.norm(record.positions, axis=-1).max() > 29
    with _headless_viewer(rrd, rbl, {"orbit"}) as client:
        client.set_time(viewer.TIMELINE, duration=91 * 200.0, play_state="paused")
        time.sleep(4.0)
        png = tmp_path / "solar.png"
        client.save_screenshot(str(png.resolve()))
        state = client.get_state()
    (orbit,) = [v for v in state.views if v.name == "orbit"]
    assert not orbit.reports, orbit.reports
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    print(f"viewer screenshot: {png}")
