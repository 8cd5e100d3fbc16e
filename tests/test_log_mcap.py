"""MCAP run logs: CDR bytes as mcap_ros2 writes them, exact round trip, crash safety, bad files, replay."""

import json
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import KEPLER_METHODS, cli_error, one_per_family
from mcap_ros2._dynamic import serialize_dynamic

import integrators
from suites import kepler
from suites.harness import cli, log_mcap, runner

ENCODERS = {name: serialize_dynamic(name, text)[name] for name, text in log_mcap.SCHEMAS.items()}


def _stamp(sec, nanosec, frame=""):
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame}


def test_state_bytes_equal_mcap_ros2():
    rng = np.random.default_rng(1)
    q, p = rng.standard_normal((5, 3)), rng.standard_normal((5, 3))
    rows = log_mcap.state_layout(3, 3).encode(
        {"t": np.arange(5) * 0.1, "step": np.arange(5), **{f"q[{i}]": q[:, i] for i in range(3)},
         **{f"p[{i}]": p[:, i] for i in range(3)}}, 5)
    for k in range(5):
        ref = ENCODERS["geomint_msgs/msg/State"]({"t": k * 0.1, "step": k, "q": list(q[k]), "p": list(p[k])})
        assert rows[k].tobytes() == bytes(ref)


@pytest.mark.parametrize("names", [["energy_error"], ["position_error", "energy_error", "angular_momentum_error"]],
                         ids=["one", "three"])
def test_joint_state_bytes_equal_mcap_ros2(names):
    values = {f"position[{i}]": [1e-3 * (i + 1), -2.5] for i in range(len(names))}
    rows = log_mcap.invariants_layout(names).encode({"sec": [0, 12], "nanosec": [5, 999_999_999], **values}, 2)
    for k, (sec, ns) in enumerate([(0, 5), (12, 999_999_999)]):
        ref = ENCODERS["sensor_msgs/msg/JointState"]({
            "header": _stamp(sec, ns), "name": names, "position": [values[f"position[{i}]"][k] for i in range(len(names))],
            "velocity": [], "effort": []})
        assert rows[k].tobytes() == bytes(ref)


@pytest.mark.parametrize("bodies", [1, 3])
def test_tf_message_bytes_equal_mcap_ros2(bodies):
    values = {}
    for b in range(bodies):
        values |= {f"sec{b}": [7], f"nanosec{b}": [11], f"x{b}": [0.5 + b], f"y{b}": [-0.25], f"z{b}": [1e-9]}
    rows = log_mcap.pose_layout(bodies).encode(values, 1)
    transforms = [{"header": _stamp(7, 11, "world"), "child_frame_id": f"body{b}",
                   "transform": {"translation": {"x": 0.5 + b, "y": -0.25, "z": 1e-9},
                                 "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}} for b in range(bodies)]
    assert rows[0].tobytes() == bytes(ENCODERS["tf2_msgs/msg/TFMessage"]({"transforms": transforms}))


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory):
    suite = kepler.make()
    result = runner.run_one(suite, "spectral-legendre-25", log_dir=tmp_path_factory.mktemp("logs"))
    return suite, result


def test_round_trip_is_exact(logged_run):
    suite, result = logged_run
    record = log_mcap.read_run(result.log_path)
    np.testing.assert_array_equal(record.steps, np.arange(suite.n_steps + 1))
    np.testing.assert_array_equal(record.times, result.trajectory.times)
    np.testing.assert_array_equal(record.q, result.trajectory.q)  # bit for bit
    np.testing.assert_array_equal(record.p, result.trajectory.p)
    assert set(record.invariants) == set(result.per_step)
    for name, values in result.per_step.items():
        np.testing.assert_array_equal(record.invariants[name], values)
    np.testing.assert_array_equal(record.positions[:, 0, :2], result.trajectory.q)
    assert np.all(record.positions[:, 0, 2] == 0)


def test_metadata_reproduces_the_run(logged_run):
    suite, result = logged_run
    meta = log_mcap.read_run(result.log_path).metadata
    assert meta["suite"] == "kepler" and meta["integrator"] == "spectral-legendre-25"
    assert json.loads(meta["params"]) == {"e": 0.6} and json.loads(meta["options"]) == {}
    assert float(meta["h"]) == 2.0 and int(meta["steps"]) == 100 and meta["status"] == "ok"
    assert meta["reference"] == suite.reference_provenance and meta["geomint_version"]
    assert json.loads(meta["metrics"])["final_position_error"] == result.metrics["final_position_error"]


def test_log_time_is_simulation_time_in_ns(logged_run):
    _, result = logged_run
    info = log_mcap.inspect_log(result.log_path)
    assert info["time_range_s"] == [0.0, 200.0]
    assert {c["topic"]: c["messages"] for c in info["channels"]} == {
        f"/kepler/spectral-legendre-25/{k}": 101 for k in ("pose", "invariants", "state")}


def test_inspect_cli_json(logged_run, capsys):
    _, result = logged_run
    assert cli.main(["inspect", str(result.log_path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["messages"] == 303 and info["run"]["integrator"] == "spectral-legendre-25"
    assert info["metrics"]["final_position_error"] == result.metrics["final_position_error"]
    assert cli.main(["inspect", str(result.log_path)]) == 0
    assert "/kepler/spectral-legendre-25/state" in capsys.readouterr().out


def test_log_every_decimates(tmp_path):
    result = runner.run_one(kepler.make(), "stormer-verlet", 0.05, 1000, log_dir=tmp_path, log_every=7)
    record = log_mcap.read_run(result.log_path)
    np.testing.assert_array_equal(record.steps, np.arange(0, 1001, 7))
    np.testing.assert_array_equal(record.q, result.trajectory.q[::7])


def test_failed_run_keeps_every_step_before_the_failure(tmp_path):
    q, p = kepler.kepler_orbit(np.array([np.pi]), 0.6)
    suite = kepler.make()
    suite = type(suite)(**{**suite.__dict__, "state0": (q[0], p[0])})
    result = runner.run_one(suite, "sprk-gauss-3", 0.5, 20, options={"max_iter": 4}, log_dir=tmp_path)
    assert result.error
    record = log_mcap.read_run(result.log_path)
    failed_step = int(result.error.split("step ")[1].split()[0])
    np.testing.assert_array_equal(record.steps, np.arange(failed_step))
    assert record.metadata["status"].startswith("failed")


def test_exception_mid_run_leaves_a_readable_log(tmp_path, monkeypatch):
    calls = []
    original = log_mcap.RunLog.write_steps

    def failing(self, steps, *args):
        calls.append(1)
        if len(calls) == 3:  # initial state, one segment, then the failure
            raise RuntimeError("forced failure")
        return original(self, steps, *args)

    monkeypatch.setattr(log_mcap.RunLog, "write_steps", failing)
    monkeypatch.setattr(runner, "LOG_SEGMENT_STEPS", 50)
    with pytest.raises(RuntimeError, match="forced failure"):
        runner.run_one(kepler.make(), "stormer-verlet", 0.05, 200, log_dir=tmp_path)
    (path,) = tmp_path.glob("*.mcap")
    record = log_mcap.read_run(path)
    np.testing.assert_array_equal(record.steps, np.arange(51))
    assert record.metadata["status"] == "interrupted: RuntimeError"


def test_sigint_mid_run_leaves_a_readable_log(tmp_path):
    argv = [sys.executable, "-m", "suites.harness.cli", "run", "kepler", "--integrator", "stormer-verlet", "--h", "1e-4",
            "--steps", "20000000", "--log", str(tmp_path)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=Path(__file__).parents[1])
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # wait until some segments are on disk
        files = list(tmp_path.glob("*.mcap"))
        if files and files[0].stat().st_size > 2_000_000:
            break
        time.sleep(0.2)
    else:
        proc.kill()
        pytest.fail("the run never wrote its first segments")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err.decode()[-2000:]
    record = log_mcap.read_run(files[0])
    assert record.metadata["status"] == "interrupted: KeyboardInterrupt"
    n = len(record.steps)
    assert n > runner.LOG_SEGMENT_STEPS  # at least the first whole segment
    np.testing.assert_array_equal(record.steps, np.arange(n))
    again = integrators.integrate(integrators.get("stormer-verlet"), kepler.HAMILTONIAN, kepler.initial_state(0.6),
                                  1e-4, n - 1)
    np.testing.assert_array_equal(record.q, again.q)


def _corrupt(kind, tmp_path, good: Path) -> Path:
    path = tmp_path / f"{kind}.mcap"
    if kind == "truncated":
        path.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    elif kind == "not-mcap":
        path.write_text("hello\n")
    elif kind == "no-metadata":
        from mcap.writer import Writer

        with open(path, "wb") as f:
            w = Writer(f)
            w.start()
            w.finish()
    return path


@pytest.mark.parametrize(("kind", "message"), [
    ("missing", "no such file"), ("truncated", "truncated or corrupt"), ("not-mcap", "not an MCAP file"),
    ("no-metadata", "no geomint.run metadata")])
@pytest.mark.parametrize("command", ["inspect", "replay", "view"])
def test_bad_files_give_a_one_line_error(kind, message, command, tmp_path, logged_run, capsys):
    path = _corrupt(kind, tmp_path, logged_run[1].log_path)
    text = cli_error(capsys, [command, str(path)])
    assert str(path) in text and message in text


@pytest.mark.parametrize("name", [pytest.param(n, marks=() if n in one_per_family(KEPLER_METHODS) else pytest.mark.slow)
                                  for n in KEPLER_METHODS])
def test_replay_is_bit_identical(name, tmp_path):
    suite = kepler.make()
    h = 2.0 if name.startswith("spectral") else 0.1
    result = runner.run_one(suite, name, h, 50, log_dir=tmp_path)
    assert result.error is None
    replay = runner.replay_log(result.log_path)
    assert replay.identical and replay.max_abs_difference == 0.0 and replay.steps_compared == 51


def test_replay_detects_a_difference(tmp_path, monkeypatch):
    result = runner.run_one(kepler.make(), "sprk-gauss-2", 0.1, 30, log_dir=tmp_path)
    original = kepler.initial_state  # a suite that now starts a few ulps away: replay must notice
    monkeypatch.setattr(kepler, "initial_state", lambda e: (original(e)[0] * (1 + 1e-15), original(e)[1]))
    assert cli.main(["replay", str(result.log_path)]) == 1


def test_run_cli_writes_logs_by_default_and_not_with_no_log(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cli.main(["run", "kepler", "--integrator", "stormer-verlet", "--steps", "5"])
    assert len(list((tmp_path / "logs").glob("kepler-stormer-verlet-*.mcap"))) == 1
    cli.main(["run", "kepler", "--integrator", "stormer-verlet", "--steps", "5", "--no-log"])
    assert len(list((tmp_path / "logs").glob("*.mcap"))) == 1


def _points_log(path, clouds):
    """A small log (three steps) with the point clouds ``{key: [(t, xyz, rgb, step), ...]}``."""
    with log_mcap.RunLog(path, suite="s", integrator="i", run={}, q_size=2, p_size=2, invariant_names=["e"],
                         point_clouds=tuple(clouds)) as log:
        log.write_steps(np.arange(3), np.arange(3) * 0.5, np.ones((3, 2)), np.ones((3, 2)), {"e": np.zeros(3)})
        for key, messages in clouds.items():
            for t, xyz, rgb, step in messages:
                log.write_points(key, t, xyz, rgb, step)
    return path


@pytest.mark.parametrize("colored", [True, False], ids=["colors", "xyz-only"])
def test_point_cloud_bytes_equal_mcap_ros2(colored, tmp_path):
    from mcap.reader import make_reader

    xyz = np.array([[1.0, -2.0, 0.1], [4.0, 5.0, 6.0e-7]])
    rgb = np.array([[255, 0, 0], [10, 20, 30]], dtype=np.uint8)
    path = _points_log(tmp_path / "p.mcap", {"samples": [(12.000000005, xyz, rgb if colored else None, 7)]})
    with open(path, "rb") as f:
        (message,) = [m for _, c, m in make_reader(f).iter_messages() if c.topic == "/s/i/samples"]
    assert (message.log_time, message.publish_time, message.sequence) == (12_000_000_005, 12_000_000_005, 7)
    names = ["x", "y", "z", "colors"] if colored else ["x", "y", "z"]
    packed = [0xFF0000FF, 0x0A141EFF]  # Rerun's Rgba32: 0xRRGGBBAA
    data = b"".join(struct.pack("<fffI", *p, c) if colored else struct.pack("<fff", *p) for p, c in zip(xyz, packed))
    ref = ENCODERS["sensor_msgs/msg/PointCloud2"]({
        "header": _stamp(12, 5, "world"), "height": 1, "width": 2,
        "fields": [{"name": n, "offset": 4 * i, "datatype": 6 if n == "colors" else 7, "count": 1}
                   for i, n in enumerate(names)],
        "is_bigendian": False, "point_step": 4 * len(names), "row_step": 8 * len(names), "data": data,
        "is_dense": True})
    assert message.data == bytes(ref)


def test_point_clouds_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    a, b = rng.standard_normal((5, 3)), rng.standard_normal((2, 3))  # the number of points may change
    colors = rng.integers(0, 256, (5, 3), dtype=np.uint8)
    path = _points_log(tmp_path / "p.mcap", {
        "samples": [(0.5, a, colors, 1), (1.0, b, np.array([[0.0, 0.5, 1.0]] * 2), 2)],
        "plain": [(0.25, a, None, None), (0.75, np.zeros((0, 3)), None, None)]})
    record = log_mcap.read_run(path)
    (t0, xyz0, rgb0), (t1, xyz1, rgb1) = record.point_clouds["samples"]
    assert (t0, t1) == (0.5, 1.0)
    np.testing.assert_array_equal(xyz0, a.astype(np.float32))  # float32 positions
    np.testing.assert_array_equal(rgb0, colors)
    np.testing.assert_array_equal(xyz1, b.astype(np.float32))
    np.testing.assert_array_equal(rgb1, [[0, 128, 255]] * 2)
    assert [(t, xyz.shape, rgb) for t, xyz, rgb in record.point_clouds["plain"]] == [(0.25, (5, 3), None),
                                                                                     (0.75, (0, 3), None)]
    np.testing.assert_array_equal(record.steps, np.arange(3))  # the other channels are untouched
    info = log_mcap.inspect_log(path)
    assert {c["topic"]: (c["schema"], c["messages"]) for c in info["channels"]}["/s/i/samples"] == (
        "sensor_msgs/msg/PointCloud2", 2)


@pytest.mark.parametrize(("call", "argument"), [
    (lambda log: log.write_points("other", 0.0, np.zeros((1, 3))), "`key`"),
    (lambda log: log.write_points("samples", 0.0, np.zeros((4, 2))), "`xyz`"),
    (lambda log: log.write_points("samples", 0.0, np.zeros(3)), "`xyz`"),
    (lambda log: log.write_points("samples", np.nan, np.zeros((1, 3))), "`t`"),
    (lambda log: log.write_points("samples", 0.0, np.zeros((1, 3)), step=-1), "`step`"),
    (lambda log: log.write_points("samples", 0.0, np.zeros((2, 3)), np.zeros((1, 3))), "`rgb`"),
    (lambda log: log.write_points("samples", 0.0, np.zeros((1, 3)), [[0.0, 1.5, 0.0]]), "`rgb`"),
    (lambda log: log.write_points("samples", 0.0, np.zeros((1, 3)), [[0, 256, 0]]), "`rgb`"),
    (lambda log: (log.write_points("samples", 0.0, np.zeros((1, 3)), [[0, 0, 0]]),
                  log.write_points("samples", 1.0, np.zeros((1, 3)))), "`rgb`"),
], ids=["unknown-key", "xyz-columns", "xyz-1d", "t-nan", "step-negative", "rgb-shape", "rgb-float-range",
        "rgb-int-range", "rgb-on-some-messages"])
def test_write_points_rejects_bad_input(call, argument, tmp_path):
    with (log_mcap.RunLog(tmp_path / "p.mcap", suite="s", integrator="i", run={}, q_size=1, p_size=1,
                          invariant_names=["e"], point_clouds=("samples",)) as log,
          pytest.raises(ValueError, match=argument)):
        call(log)


@pytest.mark.parametrize("keys", [("pose",), ("a/b",), ("",), ("a", "a")], ids=["reserved", "slash", "empty", "twice"])
def test_point_cloud_keys_are_checked(keys, tmp_path):
    with pytest.raises(ValueError, match="`point_clouds`"):
        log_mcap.RunLog(tmp_path / "p.mcap", suite="s", integrator="i", run={}, q_size=1, p_size=1,
                        invariant_names=["e"], point_clouds=keys)


@pytest.mark.parametrize("log", ["kepler-stormer-verlet-v0.1-layout.mcap", "solar_outer-kahan-li-8-v0.1-layout.mcap"])
def test_logs_written_before_the_harness_split_still_replay(log):
    """Logs written by the first package layout (suites/cli.py, float-valued flags such as pluto=0.0) replay bit
    for bit: the metadata (suite name, JSON params, options, h, steps) is all a replay needs."""
    replay = runner.replay_log(Path(__file__).parent / "data" / log)
    assert replay.identical and replay.steps_compared > 5
    assert "99e477c" in replay.logged_by
