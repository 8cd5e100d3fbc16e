"""Run logs as MCAP with ROS 2 (CDR) messages, which the Rerun viewer decodes natively.

One log per run (one suite, one integrator, one setting).  Channels:

- ``/<suite>/<integrator>/pose``: ``tf2_msgs/msg/TFMessage``, one transform per body
  (``world`` -> ``body<i>``; point masses have the identity rotation).  Rerun maps
  it to Transform3D, which stores float32.
- ``/<suite>/<integrator>/invariants``: ``sensor_msgs/msg/JointState`` whose names
  are the suite's per-step metric names and whose positions are their values;
  Rerun plots each as a named scalar series.
- ``/<suite>/<integrator>/state``: ``geomint_msgs/msg/State`` (t, step, q[], p[]),
  the exact float64 state.
- ``/<suite>/<integrator>/<key>`` for each key of ``point_clouds`` (e.g. ``samples``):
  ``sensor_msgs/msg/PointCloud2`` in the frame ``world``, float32 fields x, y, z and,
  when coloured, a uint32 field ``colors``; Rerun maps it to Points3D (see
  :meth:`RunLog.write_points`).  The number of points may change from message to message.
- a metadata record ``geomint.run`` (all strings): suite, params (JSON),
  integrator, options (JSON), h, steps, log_every, package version, git commit,
  reference provenance, and, once the run ends, ``status`` and the final
  ``metrics`` (JSON).

Log time is simulation time: t in the suite's time unit maps to
``round(t * 1e9)`` nanoseconds (so one unit reads as one second on Rerun's
timeline); the header stamps carry the same time, and the step index is the
``step`` field of the state message and the MCAP sequence number.

The messages of a channel all have the same layout (fixed names, fixed array
lengths), so they are encoded in batches with numpy into a byte template:
about 6x faster than encoding dicts one by one.  A point cloud's message is
such a template (up to the length of its data) followed by the point bytes.
``tests/test_log_mcap.py`` checks that the bytes equal those of ``mcap_ros2``'s
encoder.

Crash safety: messages are written as they come (chunked, zstd), the writer
is closed in ``finally`` (:class:`RunLog` is a context manager), SIGINT and
SIGTERM are held while a block of records is written (so an interrupt never
lands inside the writer), and the runner integrates in segments, logging each
as it finishes: an exception or SIGINT mid-run leaves a complete, readable
file with every finished segment.
"""

from __future__ import annotations

import contextlib
import json
import signal
import struct
import subprocess
import threading
from dataclasses import dataclass, field
from importlib import metadata as _pkg_metadata
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from suites.harness.tables import Tabular

__all__ = ["SCHEMAS", "CdrLayout", "LogError", "RunLog", "inspect_log", "read_run"]

_SEP = "=" * 80 + "\n"


def _msgdef(main: str, *deps: tuple[str, str]) -> str:
    return main + "".join(f"{_SEP}MSG: {name}\n{text}" for name, text in deps)


_TIME = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n")
_HEADER = ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n")
_POINT_FIELD = ("sensor_msgs/PointField", (
    "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\n"
    "uint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n"))

SCHEMAS = {
    "tf2_msgs/msg/TFMessage": _msgdef(
        "geometry_msgs/TransformStamped[] transforms\n",
        ("geometry_msgs/TransformStamped",
         "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"),
        _HEADER,
        _TIME,
        ("geometry_msgs/Transform", "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"),
        ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
        ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
    ),
    "sensor_msgs/msg/JointState": _msgdef(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
        _HEADER,
        _TIME,
    ),
    # ROS 2 sensor_msgs/msg/PointCloud2.msg and PointField.msg (rosidl text, dependencies appended as rosbag2 does).
    "sensor_msgs/msg/PointCloud2": _msgdef(
        "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\nbool is_bigendian\n"
        "uint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
        _HEADER,
        _TIME,
        _POINT_FIELD,
    ),
    # Shipped with the package: the exact float64 state of a run.
    "geomint_msgs/msg/State": "float64 t\nuint64 step\nfloat64[] q\nfloat64[] p\n",
}


class LogError(Exception):
    """A log file that cannot be read as a geomint run log; the message names the file."""


class CdrLayout:
    """Byte layout of a fixed-shape CDR message (little-endian, XCDR1, as ROS 2 writes it).

    Build it field by field in message order; constants (strings, counts) go
    into the template, named numeric fields get an offset.  Alignment is
    relative to the end of the 4-byte encapsulation header (OMG CDR; ROS 2's
    rmw serializes the same way).
    """

    def __init__(self):
        self._buf = bytearray(b"\x00\x01\x00\x00")
        self.fields: dict[str, tuple[int, str]] = {}

    def _align(self, n: int) -> None:
        self._buf += b"\x00" * (-(len(self._buf) - 4) % n)

    def _put(self, fmt: str, value, name: str | None) -> None:
        self._align(struct.calcsize(fmt))
        if name is not None:
            self.fields[name] = (len(self._buf), fmt)
        self._buf += struct.pack("<" + fmt, value)

    def uint8(self, value=0, name=None):
        self._put("B", value, name)
        return self

    def uint32(self, value=0, name=None):
        self._put("I", value, name)
        return self

    def int32(self, value=0, name=None):
        self._put("i", value, name)
        return self

    def uint64(self, value=0, name=None):
        self._put("Q", value, name)
        return self

    def float64(self, value=0.0, name=None):
        self._put("d", value, name)
        return self

    def string(self, text: str):
        data = text.encode() + b"\x00"
        self.uint32(len(data))
        self._buf += data
        return self

    def float64_array(self, n: int, name: str):
        self.uint32(n)
        for i in range(n):
            self.float64(0.0, f"{name}[{i}]")
        return self

    def encode(self, values: dict[str, np.ndarray], count: int) -> np.ndarray:
        """(count, size) uint8 rows, one message each; ``values`` maps field names to (count,) arrays."""
        rows = np.tile(np.frombuffer(bytes(self._buf), dtype=np.uint8), (count, 1))
        dtypes = {"B": "u1", "I": "<u4", "i": "<i4", "Q": "<u8", "d": "<f8"}
        for name, column in values.items():
            offset, fmt = self.fields[name]
            dt = np.dtype(dtypes[fmt])
            raw = np.ascontiguousarray(np.asarray(column, dtype=dt)).view(np.uint8).reshape(count, dt.itemsize)
            rows[:, offset:offset + dt.itemsize] = raw
        return rows


def _stamp(layout: CdrLayout, frame_id: str) -> CdrLayout:
    return layout.int32(0, "sec").uint32(0, "nanosec").string(frame_id)


def pose_layout(n_bodies: int) -> CdrLayout:
    layout = CdrLayout().uint32(n_bodies)
    for b in range(n_bodies):
        layout.int32(0, f"sec{b}").uint32(0, f"nanosec{b}").string("world").string(f"body{b}")
        for axis in "xyz":
            layout.float64(0.0, f"{axis}{b}")
        for axis, value in zip("xyzw", (0.0, 0.0, 0.0, 1.0)):
            layout.float64(value, f"r{axis}{b}")
    return layout


def invariants_layout(names) -> CdrLayout:
    layout = _stamp(CdrLayout(), "").uint32(len(names))
    for name in names:
        layout.string(name)
    layout.float64_array(len(names), "position")
    return layout.uint32(0).uint32(0)  # empty velocity and effort


def state_layout(q_size: int, p_size: int) -> CdrLayout:
    return CdrLayout().float64(0.0, "t").uint64(0, "step").float64_array(q_size, "q").float64_array(p_size, "p")


_FLOAT32, _UINT32 = 7, 6  # sensor_msgs/PointField datatypes
_POINTS = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
_COLORED_POINTS = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("colors", "<u4")])


def point_cloud_layout(colors: bool) -> CdrLayout:
    """PointCloud2 (one row of ``width`` points, frame ``world``) up to the length of ``data``; the point
    bytes and the one-byte ``is_dense`` follow it (no alignment: both are bytes)."""
    points = _COLORED_POINTS if colors else _POINTS
    layout = _stamp(CdrLayout(), "world").uint32(1).uint32(0, "width").uint32(len(points.names))
    for name in points.names:
        offset, datatype = points.fields[name][1], _UINT32 if name == "colors" else _FLOAT32
        layout.string(name).uint32(offset).uint8(datatype).uint32(1)
    layout.uint8(0)  # is_bigendian = false (a CDR bool is one byte)
    return layout.uint32(points.itemsize).uint32(0, "row_step").uint32(0, "data_length")


def _rgba32(rgb, n: int) -> np.ndarray:
    """Colours (n, 3), integers in [0, 255] or floats in [0, 1], packed as Rerun's Rgba32 (0xRRGGBBAA, opaque)."""
    rgb = np.asarray(rgb)
    if rgb.shape != (n, 3):
        raise ValueError(f"`rgb` must have shape ({n}, 3), one colour per point of `xyz`, got {rgb.shape}.")
    if np.issubdtype(rgb.dtype, np.floating):
        if not np.all((rgb >= 0.0) & (rgb <= 1.0)):
            raise ValueError("`rgb` given as floats must lie in [0, 1].")
        rgb = np.round(rgb * 255.0)
    elif np.issubdtype(rgb.dtype, np.integer):
        if rgb.size and (rgb.min() < 0 or rgb.max() > 255):
            raise ValueError("`rgb` given as integers must lie in [0, 255].")
    else:
        raise ValueError(f"`rgb` must be uint8 or floats in [0, 1], got dtype {rgb.dtype}.")
    c = rgb.astype(np.uint32)
    return (c[:, 0] << 24) | (c[:, 1] << 16) | (c[:, 2] << 8) | np.uint32(0xFF)


def _point_mass_pose(q):
    """One point mass at q (padded to 3D) with the identity rotation."""
    k = len(q)
    pos = np.zeros((k, 1, 3))
    pos[:, 0, : min(3, q.shape[1])] = q[:, :3]
    quat = np.zeros((k, 1, 4))
    quat[:, 0, 3] = 1.0
    return pos, quat


@contextlib.contextmanager
def _interrupts_deferred():
    """Hold SIGINT/SIGTERM while a block of records is written, so that Ctrl-C lands between
    records (a KeyboardInterrupt inside the writer would leave a half-written chunk)."""
    signals = {signal.SIGINT, signal.SIGTERM}
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _time_ns(t) -> np.ndarray:
    return np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], check=False, capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).parent)
        return out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def package_version() -> str:
    try:
        return _pkg_metadata.version("geomint")
    except _pkg_metadata.PackageNotFoundError:
        return "unknown"


@dataclass
class _Channel:
    id: int
    layout: CdrLayout


@dataclass
class _PointCloudChannel:
    id: int
    colored: bool | None = None  # fixed by the first message


class RunLog:
    """Writer of one run's log; use as a context manager so it is closed on any exit.

    ``pose(q)`` maps a block of configurations (k, ...) to body positions
    (k, n_bodies, 3) and unit quaternions (k, n_bodies, 4) in (x, y, z, w)
    order; the default treats a vector q as one point mass (padded to 3D,
    identity rotation).  ``q_size`` and ``p_size`` are the flattened sizes of
    one configuration and one momentum.  Each key of ``point_clouds`` adds a
    PointCloud2 channel ``/<suite>/<integrator>/<key>`` written by :meth:`write_points`.
    """

    def __init__(self, path, *, suite: str, integrator: str, run: dict, q_size: int, p_size: int,
                 invariant_names, n_bodies: int = 1, pose=None, log_every: int = 1,
                 point_clouds: tuple[str, ...] = ()):
        if isinstance(log_every, bool) or int(log_every) != log_every or log_every < 1:
            raise ValueError(f"`log_every` must be a positive integer, got {log_every!r}.")
        point_clouds = tuple(point_clouds)
        for key in point_clouds:
            if not isinstance(key, str) or not key or "/" in key or key in ("pose", "invariants", "state"):
                raise ValueError(f"`point_clouds` keys must be non-empty names without '/' other than pose, "
                                 f"invariants and state, got {key!r}.")
        if len(set(point_clouds)) != len(point_clouds):
            raise ValueError(f"`point_clouds` keys must be unique, got {point_clouds!r}.")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.log_every = int(log_every)
        self.pose = pose or _point_mass_pose
        self.invariant_names = list(invariant_names)
        self._file = open(self.path, "wb")  # noqa: SIM115 -- open for the writer's life, closed in close()
        # No per-message index records: they halve the Python writer's speed, and readers
        # (mcap, Rerun) find messages through the chunk index, which is kept.
        self._writer = Writer(self._file, compression=CompressionType.ZSTD,
                              index_types=IndexType.ALL & ~IndexType.MESSAGE)
        self._writer.start(profile="ros2", library=f"geomint/{package_version()}")
        self._run = {
            "suite": suite, "integrator": integrator, "log_every": str(self.log_every),
            "geomint_version": package_version(), "git_commit": _git_commit(), "status": "running",
            **{k: v if isinstance(v, str) else json.dumps(v) for k, v in run.items()},
        }
        prefix = f"/{suite}/{integrator}"
        self._channels = {}
        for key, datatype, layout in (("pose", "tf2_msgs/msg/TFMessage", pose_layout(n_bodies)),
                                      ("invariants", "sensor_msgs/msg/JointState",
                                       invariants_layout(self.invariant_names)),
                                      ("state", "geomint_msgs/msg/State", state_layout(q_size, p_size))):
            schema = self._writer.register_schema(datatype, "ros2msg", SCHEMAS[datatype].encode())
            channel = self._writer.register_channel(f"{prefix}/{key}", "cdr", schema)
            self._channels[key] = _Channel(channel, layout)
        self._point_clouds = {}
        if point_clouds:
            datatype = "sensor_msgs/msg/PointCloud2"
            schema = self._writer.register_schema(datatype, "ros2msg", SCHEMAS[datatype].encode())
            for key in point_clouds:
                self._point_clouds[key] = _PointCloudChannel(self._writer.register_channel(f"{prefix}/{key}", "cdr",
                                                                                           schema))
        self._point_layouts = {colored: point_cloud_layout(colored) for colored in (False, True)}
        self.n_bodies, self.q_size, self.p_size = n_bodies, q_size, p_size
        self.messages = 0
        self._closed = False

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and self._run["status"] == "running":
            self._run["status"] = f"interrupted: {exc_type.__name__}"
        self.close()
        return False

    def write_steps(self, steps, times, q, p, invariants: dict) -> None:
        """Log a block of consecutive steps (indices ``steps``), keeping every ``log_every``-th."""
        steps = np.asarray(steps)
        keep = steps % self.log_every == 0
        if not keep.any():
            return
        steps, times, q, p = steps[keep], np.asarray(times)[keep], np.asarray(q)[keep], np.asarray(p)[keep]
        k = len(steps)
        ns = _time_ns(times)
        sec, nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        pos, quat = self.pose(q)
        pose_values = {}
        for b in range(self.n_bodies):
            pose_values |= {f"sec{b}": sec, f"nanosec{b}": nanosec}
            pose_values |= {f"{axis}{b}": pos[:, b, i] for i, axis in enumerate("xyz")}
            pose_values |= {f"r{axis}{b}": quat[:, b, i] for i, axis in enumerate("xyzw")}
        q, p = q.reshape(k, -1), p.reshape(k, -1)
        inv_values = {"sec": sec, "nanosec": nanosec}
        inv_values |= {f"position[{i}]": np.asarray(invariants[n])[keep] for i, n in enumerate(self.invariant_names)}
        state_values = {"t": times, "step": steps}
        state_values |= {f"q[{i}]": q[:, i] for i in range(self.q_size)}
        state_values |= {f"p[{i}]": p[:, i] for i in range(self.p_size)}
        blocks = [(self._channels[key], self._channels[key].layout.encode(values, k))
                  for key, values in (("pose", pose_values), ("invariants", inv_values), ("state", state_values))]
        add = self._writer.add_message
        with _interrupts_deferred():
            for i in range(k):
                t, seq = int(ns[i]), int(steps[i])
                for channel, rows in blocks:
                    add(channel.id, t, rows[i].tobytes(), t, seq)
        self.messages += 3 * k

    def write_points(self, key: str, t: float, xyz, rgb=None, step: int | None = None) -> None:
        """Log one point cloud (e.g. an ensemble) on ``/<suite>/<integrator>/<key>`` at simulation time ``t``.

        ``xyz`` (n, 3) is stored as float32 fields x, y, z; ``rgb`` (n, 3), integers in [0, 255] or
        floats in [0, 1], as a uint32 field ``colors`` packed 0xRRGGBBAA (opaque).  Why: Rerun's (0.41 to 0.46)
        PointCloud2 decoder makes ``Points3D:positions`` of x, y, z and passes every other field through
        as a component ``Points3D:<name>`` (rerun-io/rerun,
        ``crates/data_flow/re_mcap/src/parsers/ros2msg/sensor_msgs/point_cloud_2.rs``); it has no colour
        decoding, so PCL's ``rgb``/``rgba`` fields (which RViz and Foxglove read) are not drawn, while a
        field named ``colors`` lands on ``Points3D:colors``, an Rgba32 (u32 0xRRGGBBAA), and is drawn.
        The decoder takes the field list of a channel's first message for all of them, so the messages
        of one key are all coloured or all not.  ``step`` is the MCAP sequence number (0 if None).
        """
        if key not in self._point_clouds:
            raise ValueError(f"`key` must be one of the `point_clouds` of this log {tuple(self._point_clouds)}, "
                             f"got {key!r}.")
        xyz = np.asarray(xyz, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ValueError(f"`xyz` must have shape (n, 3), got {xyz.shape}.")
        if np.ndim(t) != 0 or not np.isfinite(t):
            raise ValueError(f"`t` must be a finite time, got {t!r}.")
        if step is not None and (isinstance(step, bool) or int(step) != step or not 0 <= step < 2**32):
            raise ValueError(f"`step` must be a non-negative integer below 2**32, got {step!r}.")
        channel, n = self._point_clouds[key], len(xyz)
        colors = None if rgb is None else _rgba32(rgb, n)
        if channel.colored is None:
            channel.colored = colors is not None
        elif channel.colored != (colors is not None):
            raise ValueError(f"`rgb` must be given on every message of point cloud {key!r} or on none (Rerun "
                             "reads the fields of a channel's first message only).")
        xyz32 = xyz.astype(np.float32)
        points = np.empty(n, _COLORED_POINTS if channel.colored else _POINTS)
        points["x"], points["y"], points["z"] = xyz32.T
        if colors is not None:
            points["colors"] = colors
        ns = int(_time_ns(t))
        size = n * points.dtype.itemsize
        head = self._point_layouts[channel.colored].encode(
            {"sec": [ns // 1_000_000_000], "nanosec": [ns % 1_000_000_000], "width": [n], "row_step": [size],
             "data_length": [size]}, 1)[0]
        dense = bool(np.isfinite(xyz32).all())  # is_dense: no invalid (non-finite) points
        data = head.tobytes() + points.tobytes() + bytes([dense])
        with _interrupts_deferred():
            self._writer.add_message(channel.id, ns, data, ns, 0 if step is None else int(step))
        self.messages += 1

    def finish(self, status: str, metrics: dict | None = None) -> None:
        self._run["status"] = status
        if metrics is not None:
            self._run["metrics"] = json.dumps(metrics)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            with _interrupts_deferred():
                self._writer.add_metadata("geomint.run", self._run)
                self._writer.finish()
        finally:
            self._file.close()


def _open_reader(path):
    path = Path(path)
    if not path.is_file():
        raise LogError(f"{path}: no such file")
    stream = open(path, "rb")  # noqa: SIM115 -- returned to the caller, who closes it
    try:
        head = stream.read(8)
        if head != b"\x89MCAP0\r\n":
            raise LogError(f"{path}: not an MCAP file")
        stream.seek(0)
        return stream, make_reader(stream)
    except Exception:
        stream.close()
        raise


def _run_metadata(path, reader) -> dict:
    try:
        for record in reader.iter_metadata():
            if record.name == "geomint.run":
                return dict(record.metadata)
    except (McapError, struct.error, EOFError, ValueError) as exc:
        raise LogError(f"{path}: truncated or corrupt MCAP ({exc})") from None
    raise LogError(f"{path}: no geomint.run metadata (not a geomint run log)")


@dataclass
class RunRecord(Tabular):
    """A log read back: metadata and the decoded channels as arrays; as a table, one row per logged step
    (step, t, the state's q and p components, the invariants)."""

    metadata: dict
    steps: np.ndarray
    times: np.ndarray
    q: np.ndarray
    p: np.ndarray
    invariants: dict
    positions: np.ndarray  # (k, n_bodies, 3) from the pose channel
    # key -> [(t, xyz (n, 3) float64 from float32, rgb (n, 3) uint8 or None)], one per PointCloud2 message
    point_clouds: dict = field(default_factory=dict)

    def rows(self) -> list[dict]:
        return [{"step": int(self.steps[k]), "t": float(self.times[k]),
                 **{f"q{i}": float(x) for i, x in enumerate(self.q[k])},
                 **{f"p{i}": float(x) for i, x in enumerate(self.p[k])},
                 **{name: float(v[k]) for name, v in self.invariants.items()}} for k in range(len(self.steps))]


def _points(msg) -> tuple[float, np.ndarray, np.ndarray | None]:
    """(t, xyz, rgb) of a PointCloud2 as :meth:`RunLog.write_points` writes it (float32 x, y, z; uint32 colors)."""
    names = [f.name for f in msg.fields]
    dtype = np.dtype({"names": names, "formats": ["<u4" if name == "colors" else "<f4" for name in names],
                      "offsets": [f.offset for f in msg.fields], "itemsize": msg.point_step})
    points = np.frombuffer(bytes(msg.data), dtype, count=msg.width * msg.height)
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(np.float64)
    rgb = None
    if "colors" in names:
        rgb = np.stack([points["colors"] >> shift for shift in (24, 16, 8)], axis=1).astype(np.uint8)
    stamp = msg.header.stamp
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) / 1e9, xyz, rgb


def read_run(path) -> RunRecord:
    """Decode a run log with the ``mcap`` reader and ``mcap_ros2``'s decoder."""
    from mcap_ros2.decoder import DecoderFactory

    stream, reader = _open_reader(path)
    with stream:
        meta = _run_metadata(path, reader)
        stream.seek(0)
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        states, invariants, poses, clouds = [], [], [], {}
        try:
            for schema, channel, _, msg in reader.iter_decoded_messages(log_time_order=False):
                kind = channel.topic.rsplit("/", 1)[-1]
                if schema.name == "sensor_msgs/msg/PointCloud2":
                    clouds.setdefault(kind, []).append(_points(msg))
                elif kind == "state":
                    states.append((msg.step, msg.t, list(msg.q), list(msg.p)))
                elif kind == "invariants":
                    invariants.append(list(msg.position))
                    names = list(msg.name)
                elif kind == "pose":
                    poses.append([[tr.transform.translation.x, tr.transform.translation.y,
                                   tr.transform.translation.z] for tr in msg.transforms])
        except (McapError, struct.error, EOFError, ValueError) as exc:
            raise LogError(f"{path}: truncated or corrupt MCAP ({exc})") from None
    if not states:
        return RunRecord(meta, np.zeros(0, int), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)), {},
                         np.zeros((0, 0, 3)), clouds)
    values = np.array(invariants)
    return RunRecord(
        meta,
        np.array([s[0] for s in states]),
        np.array([s[1] for s in states]),
        np.array([s[2] for s in states]),
        np.array([s[3] for s in states]),
        {name: values[:, i] for i, name in enumerate(names)},
        np.array(poses),
        clouds,
    )


def inspect_log(path) -> dict:
    """Channels with message counts, time range, run metadata (final metrics included)."""
    stream, reader = _open_reader(path)
    with stream:
        meta = _run_metadata(path, reader)
        try:
            summary = reader.get_summary()
        except (McapError, struct.error, EOFError, ValueError) as exc:
            raise LogError(f"{path}: truncated or corrupt MCAP ({exc})") from None
    if summary is None or summary.statistics is None:
        raise LogError(f"{path}: MCAP has no summary (was the writer closed?)")
    stats = summary.statistics
    channels = [{"topic": ch.topic, "schema": summary.schemas[ch.schema_id].name,
                 "messages": stats.channel_message_counts.get(cid, 0)} for cid, ch in summary.channels.items()]
    return {
        "file": str(path), "channels": channels, "messages": stats.message_count,
        "time_range_s": [stats.message_start_time / 1e9, stats.message_end_time / 1e9],
        "run": {k: v for k, v in meta.items() if k != "metrics"},
        "metrics": json.loads(meta["metrics"]) if "metrics" in meta else None,
    }
