#!/usr/bin/env python3
"""Checks an MCAP written by fsg-io's McapWriter with the Python tools (not run by cargo).

    pip install mcap mcap-ros2-support rosbags
    FSG_IO_KEEP_MCAP=/tmp/fsgio.mcap cargo test -p fsg-io --test mcap written_files_read_back
    python3 crates/fsg-io/tests/py/check_mcap.py /tmp/fsgio.mcap

1. Python `mcap` reads it with CRC validation and sees profile ros2 and the QoS metadata.
2. `mcap-ros2-support` decodes every message from the embedded schema texts.
3. `rosbags` (AnyReader, the reader evo uses) opens it and deserialises every message.
Exits non-zero on the first failure.

    python3 crates/fsg-io/tests/py/check_mcap.py --write /tmp/pybag   # a rosbag2 directory
    FSG_IO_PY_MCAP=/tmp/pybag cargo test -p fsg-io --test mcap python_written_file
"""
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main(path: str) -> None:
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2", header.profile
        summary = reader.get_summary()
        for ch in summary.channels.values():
            assert "offered_qos_profiles" in ch.metadata, ch.topic
        counts = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/scan":
                assert len(decoded.ranges) > 0
                stamp = decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
                assert stamp == message.log_time, (stamp, message.log_time)
            if channel.topic == "/map_segments":
                assert decoded.markers[-1].type == 5  # LINE_LIST
        print("mcap + mcap-ros2-support:", counts)

    from rosbags.highlevel import AnyReader

    n = 0
    with AnyReader([Path(path)]) as r:
        for conn, t, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            n += 1
            if conn.msgtype == "nav_msgs/msg/Odometry":
                assert abs(msg.pose.covariance[35]) > 0
    print("rosbags AnyReader: %d messages" % n)
    print("OK")


def write(path: str) -> None:
    """Writes a ROS 2 MCAP with rosbags (20 LaserScans of 361 beams, 20 Odometry) for the Rust
    reader: FSG_IO_PY_MCAP=PATH cargo test -p fsg-io --test mcap python_written_file."""
    import math

    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    out = Path(path)
    with Writer(out, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        cs = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        co = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        for i in range(20):
            sec, ns = 1700000000 + i, 500000000
            hdr = lambda f: T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=ns), frame_id=f)
            scan = T["sensor_msgs/msg/LaserScan"](
                header=hdr("laser"), angle_min=-math.pi / 2, angle_max=math.pi / 2,
                angle_increment=math.radians(0.5), time_increment=0.0, scan_time=0.2131,
                range_min=0.0, range_max=8.0,
                ranges=np.full(361, 1.0 + i, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))
            P = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=0.1 * i, y=0.0, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(0.05 * i), w=math.cos(0.05 * i)))
            cov = np.zeros(36); cov[0] = 0.01; cov[35] = 0.02
            odom = T["nav_msgs/msg/Odometry"](
                header=hdr("odom"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=P, covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=0.3, y=0.0, z=0.0),
                                                       angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
                    covariance=np.zeros(36)))
            t = sec * 10**9 + ns
            w.write(co, t, ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
            w.write(cs, t, ts.serialize_cdr(scan, "sensor_msgs/msg/LaserScan"))
    print("wrote", out)


if __name__ == "__main__":
    if sys.argv[1] == "--write":
        write(sys.argv[2])
    else:
        main(sys.argv[1])
