"""fsg-cli against the Python ROS tooling: real ROS 2 and ROS 1 MCAP logs written with
rosbags / mcap / mcap-ros2-support are replayed; the results MCAP is read back with rosbags and
the TUM trajectory with evo; a corrupt and a truncated log are tried. A few seconds in all."""

import subprocess
from pathlib import Path

import numpy as np
import pytest

from room import ANGLE_INC, ANGLE_MIN, BEAMS, ranges_in_box, trajectory

rosbags = pytest.importorskip("rosbags")
mcap_writer = pytest.importorskip("mcap.writer")
mcap_ros2_writer = pytest.importorskip("mcap_ros2.writer")
evo_fi = pytest.importorskip("evo.tools.file_interface")

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

N = 150  # scans: a few seconds of replay
RATE = 10.0  # Hz


def _scene():
    """Stamps (s), true poses and ranges of a drive through a 8 m × 6 m box."""
    poses = trajectory(N)
    stamps = 100.0 + np.arange(N) / RATE
    rng = np.random.default_rng(7)
    ranges = [ranges_in_box(p, noise=0.005, rng=rng).astype(np.float32) for p in poses]
    return stamps, poses, ranges


def _quat(phi):
    return np.sin(phi / 2.0), np.cos(phi / 2.0)


def _msgs(ts, stamp, pose, ranges, seq=None):
    """The LaserScan and Odometry messages of one scan; `seq` given for ROS 1 headers."""
    T = ts.types
    sec, nsec = int(stamp), int(round((stamp - int(stamp)) * 1e9))
    time = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    extra = {} if seq is None else {"seq": seq}
    hdr = lambda frame: T["std_msgs/msg/Header"](stamp=time, frame_id=frame, **extra)  # noqa: E731
    scan = T["sensor_msgs/msg/LaserScan"](
        header=hdr("laser"),
        angle_min=ANGLE_MIN,
        angle_max=ANGLE_MIN + ANGLE_INC * (BEAMS - 1),
        angle_increment=ANGLE_INC,
        time_increment=0.0,
        scan_time=1.0 / RATE,
        range_min=0.05,
        range_max=8.0,
        ranges=ranges,
        intensities=np.zeros(0, dtype=np.float32),
    )
    qz, qw = _quat(pose[2])
    geo = lambda n: T[f"geometry_msgs/msg/{n}"]  # noqa: E731
    p = geo("Pose")(
        position=geo("Point")(x=pose[0], y=pose[1], z=0.0),
        orientation=geo("Quaternion")(x=0.0, y=0.0, z=qz, w=qw),
    )
    odom = T["nav_msgs/msg/Odometry"](
        header=hdr("odom"),
        child_frame_id="base_link",
        pose=geo("PoseWithCovariance")(pose=p, covariance=np.zeros(36)),
        twist=geo("TwistWithCovariance")(
            twist=geo("Twist")(
                linear=geo("Vector3")(x=0.0, y=0.0, z=0.0),
                angular=geo("Vector3")(x=0.0, y=0.0, z=0.0),
            ),
            covariance=np.zeros(36),
        ),
    )
    return scan, odom


def write_rosbag2(path):
    """A rosbag2 directory (MCAP storage) written by rosbags: /scan and /odom."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    stamps, poses, ranges = _scene()
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        cs = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        co = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        for t, p, r in zip(stamps, poses, ranges):
            scan, odom = _msgs(ts, t, p, r)
            ns = int(round(t * 1e9))
            w.write(cs, ns, ts.serialize_cdr(scan, "sensor_msgs/msg/LaserScan"))
            w.write(co, ns, ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
    return stamps, poses


def write_mcap_ros2(path):
    """A bare .mcap written by mcap-ros2-support (its own CDR encoder), schema texts from
    rosbags."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    stamps, poses, ranges = _scene()
    with open(path, "wb") as f:
        w = mcap_ros2_writer.Writer(f)
        schema = w.register_msgdef(
            "sensor_msgs/msg/LaserScan",
            ts.generate_msgdef("sensor_msgs/msg/LaserScan", ros_version=2)[0],
        )
        for i, (t, r) in enumerate(zip(stamps, ranges)):
            sec, nsec = int(t), int(round((t - int(t)) * 1e9))
            msg = {
                "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "laser"},
                "angle_min": ANGLE_MIN,
                "angle_max": ANGLE_MIN + ANGLE_INC * (BEAMS - 1),
                "angle_increment": ANGLE_INC,
                "time_increment": 0.0,
                "scan_time": 1.0 / RATE,
                "range_min": 0.05,
                "range_max": 8.0,
                "ranges": [float(x) for x in r],
                "intensities": [],
            }
            ns = int(round(t * 1e9))
            w.write_message("/scan", schema, msg, log_time=ns, publish_time=ns, sequence=i)
        w.finish()
    return stamps, poses


def write_mcap_ros1(path):
    """A ROS 1 MCAP (ros1msg schemas, ros1 messages) written with mcap + rosbags' ROS 1
    serializer: /scan and /odom."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    stamps, poses, ranges = _scene()
    with open(path, "wb") as f:
        w = mcap_writer.Writer(f)
        w.start(profile="ros1", library="fsgslam tests")
        ids = {}
        for topic, typ in (("/scan", "sensor_msgs/msg/LaserScan"), ("/odom", "nav_msgs/msg/Odometry")):
            text, _md5 = ts.generate_msgdef(typ, ros_version=1)
            sid = w.register_schema(typ.replace("/msg/", "/"), "ros1msg", text.encode())
            ids[topic] = w.register_channel(topic, "ros1", sid)
        for i, (t, p, r) in enumerate(zip(stamps, poses, ranges)):
            scan, odom = _msgs(ts, t, p, r, seq=i)
            ns = int(round(t * 1e9))
            for topic, msg, typ in ((
                "/scan", scan, "sensor_msgs/msg/LaserScan"), ("/odom", odom, "nav_msgs/msg/Odometry")):
                data = bytes(ts.serialize_ros1(msg, typ))
                w.add_message(ids[topic], log_time=ns, data=data, publish_time=ns, sequence=i)
        w.finish()
    return stamps, poses


def replay(fsg_cli, log, out, *extra):
    return subprocess.run(
        [fsg_cli, "replay", str(log), "--out", str(out), "--range-mode", "8m", "--quiet", *extra],
        capture_output=True,
        text=True,
    )


def check_results(out, stamps, poses, odometry=True):
    """The results folder: trajectory.tum through evo, results.mcap through rosbags."""
    traj = evo_fi.read_tum_trajectory_file(str(out / "trajectory.tum"))
    assert traj.num_poses == len(stamps)
    np.testing.assert_allclose(traj.timestamps, stamps, atol=1e-6)
    # The estimate in the frame of the first pose, against the truth in that frame.
    x0, y0, p0 = poses[0]
    c, s = np.cos(p0), np.sin(p0)
    rel = np.stack([c * (poses[:, 0] - x0) + s * (poses[:, 1] - y0),
                    -s * (poses[:, 0] - x0) + c * (poses[:, 1] - y0)], axis=1)
    err = np.hypot(*(traj.positions_xyz[:, :2] - rel).T)
    assert err.max() < 0.3, err.max()

    counts, grids, markers = {}, [], []
    with AnyReader([out / "results.mcap"]) as reader:
        for conn, _t, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/fsg":
                grids.append(reader.deserialize(raw, conn.msgtype))
            elif conn.topic == "/map_segments":
                markers.append(reader.deserialize(raw, conn.msgtype))
            elif conn.topic == "/slam/pose" and counts[conn.topic] == 1:
                pose = reader.deserialize(raw, conn.msgtype)
                assert pose.header.frame_id == "map"
                cov = np.asarray(pose.pose.covariance).reshape(6, 6)
                assert np.all(np.diag(cov)[[0, 1, 5]] >= 0.0)
    assert counts["/scan"] == len(stamps)
    assert counts["/slam/pose"] == len(stamps)
    assert counts["/tf"] == len(stamps) and counts["/tf_static"] == 1
    assert counts.get("/odom", 0) == (len(stamps) if odometry else 0)
    assert counts["/slam/path"] == 1
    assert grids, "no /fsg OccupancyGrid"
    for g in grids:
        data = np.asarray(g.data)
        assert g.info.width * g.info.height == data.size
        assert data.min() >= -1 and data.max() <= 100
        assert abs(g.info.resolution - 0.05) < 1e-6
        assert g.header.frame_id == "map"
    last = np.asarray(grids[-1].data)
    assert (last >= 60).sum() > 50, "the walls have support"
    (m,) = markers[-1].markers
    # The scanner looks ahead: the front and the two side walls.
    assert m.type == 5 and len(m.points) % 2 == 0 and len(m.points) >= 6


def test_rosbag2_directory_from_rosbags(fsg_cli, tmp_path):
    stamps, poses = write_rosbag2(tmp_path / "bag")
    r = replay(fsg_cli, tmp_path / "bag", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    check_results(tmp_path / "out", stamps, poses)


def test_bare_mcap_from_mcap_ros2_support_lidar_only(fsg_cli, tmp_path):
    stamps, poses = write_mcap_ros2(tmp_path / "scans.mcap")
    r = replay(fsg_cli, tmp_path / "scans.mcap", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    check_results(tmp_path / "out", stamps, poses, odometry=False)


def test_ros1_mcap(fsg_cli, tmp_path):
    stamps, poses = write_mcap_ros1(tmp_path / "ros1.mcap")
    r = replay(fsg_cli, tmp_path / "ros1.mcap", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    check_results(tmp_path / "out", stamps, poses)


def test_sim_and_convert_outputs_open_in_rosbags(fsg_cli, tmp_path):
    sim = tmp_path / "sim.mcap"
    subprocess.run([fsg_cli, "sim", "corridor-people", str(sim), "--scans", "50"], check=True,
                   capture_output=True)
    topics = {}
    with AnyReader([sim]) as reader:
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            topics[conn.topic] = topics.get(conn.topic, 0) + 1
            if conn.topic == "/ground_truth/walls":
                assert len(msg.markers[0].points) >= 4
    assert topics["/scan"] == topics["/odom"] == topics["/ground_truth/odom"] == 50


def _broken(fsg_cli, tmp_path, mutate):
    stamps, poses = write_rosbag2(tmp_path / "bag")
    (mcap,) = (tmp_path / "bag").glob("*.mcap")
    data = bytearray(mcap.read_bytes())
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(mutate(data))
    out = tmp_path / "out"
    r = replay(fsg_cli, bad, out)
    assert r.returncode != 0
    assert "bad.mcap" in r.stderr, r.stderr
    return out, r.stderr


def test_truncated_log_reports_and_keeps_valid_outputs(fsg_cli, tmp_path):
    out, err = _broken(fsg_cli, tmp_path, lambda d: bytes(d[: len(d) // 2]))
    traj = evo_fi.read_tum_trajectory_file(str(out / "trajectory.tum"))
    assert 0 < traj.num_poses < N
    with AnyReader([out / "results.mcap"]) as reader:
        n = sum(1 for c, _t, _r in reader.messages() if c.topic == "/slam/pose")
    assert n == traj.num_poses


def test_corrupt_log_reports_the_file(fsg_cli, tmp_path):
    def corrupt(d):
        # Walk the records (opcode u8, length u64 LE) to the first one past the middle and
        # damage its length field: what follows cannot be parsed.
        pos = 8
        while pos < len(d) // 2:
            pos += 9 + int.from_bytes(d[pos + 1 : pos + 9], "little")
        d[pos + 1 : pos + 9] = b"\xff" * 8
        return bytes(d)

    out, err = _broken(fsg_cli, tmp_path, corrupt)
    assert "results written" in err, err
    # The damaged record may lie past the last message (rosbags writes large chunks): what was
    # read is in valid outputs either way.
    traj = evo_fi.read_tum_trajectory_file(str(out / "trajectory.tum"))
    assert 0 < traj.num_poses <= N
