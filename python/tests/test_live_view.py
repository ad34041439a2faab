"""The live view of `fsg-cli replay --foxglove`: a Foxglove WebSocket client on the loopback
address sees the channels of results.mcap advertised, subscribes to all of them, and every
message it receives decodes with the schema its channel advertised (the ROS 2 CDR decoder of
`mcap-ros2-support`, independent of fsgslam's own)."""

import asyncio
import json
import re
import struct
import subprocess

import pytest

websockets = pytest.importorskip("websockets")
mcap_records = pytest.importorskip("mcap.records")
mcap_ros2_decoder = pytest.importorskip("mcap_ros2.decoder")

TOPICS = {
    "/scan": "sensor_msgs/msg/LaserScan",
    "/scan_filtered": "sensor_msgs/msg/LaserScan",
    "/slam/pose": "nav_msgs/msg/Odometry",
    "/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/slam/path": "nav_msgs/msg/Path",
    "/map_segments": "visualization_msgs/msg/MarkerArray",
    "/fsg": "nav_msgs/msg/OccupancyGrid",
    "/map": "nav_msgs/msg/OccupancyGrid",
}

#: Opcode of a server's binary message frame (subprotocol `foxglove.sdk.v1`: schemas inline).
MESSAGE_DATA = 0x01


async def watch(port, seconds):
    """Connects, subscribes to every advertised channel, and collects the messages until the
    server closes or `seconds` pass: the channels by id and the messages as (channel id, log
    time ns, payload)."""
    url = f"ws://127.0.0.1:{port}"
    channels, messages = {}, []
    async with websockets.connect(
        url, subprotocols=["foxglove.sdk.v1"], max_size=None
    ) as ws:
        loop = asyncio.get_running_loop()
        end = loop.time() + seconds
        subs = {}
        try:
            while loop.time() < end:
                frame = await asyncio.wait_for(ws.recv(), timeout=end - loop.time())
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op.get("op") == "advertise":
                        new = []
                        for c in op["channels"]:
                            channels[c["id"]] = c
                            sub = len(subs) + 1
                            subs[sub] = c["id"]
                            new.append({"id": sub, "channelId": c["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                    continue
                if frame[0] == MESSAGE_DATA:
                    sub, log_time = struct.unpack_from("<IQ", frame, 1)
                    messages.append((subs[sub], log_time, bytes(frame[13:])))
        except (asyncio.TimeoutError, websockets.ConnectionClosed):
            pass
    return channels, messages


def test_replay_serves_the_results_topics_to_a_foxglove_client(fsg_cli, tmp_path):
    log = tmp_path / "corridor.mcap"
    subprocess.run(
        [fsg_cli, "sim", "corridor-people", str(log), "--scans", "600"],
        check=True,
        capture_output=True,
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [fsg_cli, "replay", str(log), "--out", str(out), "--quiet",
         "--foxglove", "127.0.0.1:0", "--rate", "1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = None
        for line in proc.stderr:
            m = re.search(r"live view: Foxglove WebSocket on ws://127\.0\.0\.1:(\d+)", line)
            if m:
                port = int(m.group(1))
                break
        assert port, "the replay did not say where the live view is"
        channels, messages = asyncio.run(watch(port, 60))
        rest = proc.stderr.read()
        assert proc.wait(timeout=60) == 0, rest
    finally:
        proc.kill()

    advertised = {c["topic"]: c for c in channels.values()}
    assert set(advertised) == set(TOPICS)
    decoders = {}
    for topic, c in advertised.items():
        assert c["encoding"] == "cdr"
        assert c["schemaName"] == TOPICS[topic]
        assert c["schemaEncoding"] == "ros2msg"
        schema = mcap_records.Schema(
            id=c["id"], name=c["schemaName"], encoding="ros2msg", data=c["schema"].encode()
        )
        decoders[c["id"]] = mcap_ros2_decoder.DecoderFactory().decoder_for("cdr", schema)

    seen = {}
    for channel, _, payload in messages:
        msg = decoders[channel](payload)
        seen.setdefault(channels[channel]["topic"], []).append(msg)
    # The replay starts only once the client may connect: every scan after the first second
    # of the log is there, with its estimate and transforms.
    for topic in ["/scan", "/scan_filtered", "/slam/pose", "/odom", "/tf", "/slam/path",
                  "/map_segments"]:
        assert topic in seen, f"no message on {topic}"
    assert len(seen["/scan"]) > 400
    scan = seen["/scan"][-1]
    assert scan.header.frame_id == "laser" and len(scan.ranges) == 361
    pose = seen["/slam/pose"][-1]
    assert pose.header.frame_id == "map" and pose.child_frame_id == "base_link"
    assert len(pose.pose.covariance) == 36
    tf = seen["/tf"][-1]
    assert [t.child_frame_id for t in tf.transforms] == ["odom", "base_link"]
    path = seen["/slam/path"][-1]
    assert len(path.poses) > 10
    segments = seen["/map_segments"][-1].markers[0]
    assert len(segments.points) >= 2 and len(segments.points) % 2 == 0

    summary = json.loads((out / "summary.json").read_text())
    view = summary["live_view"]
    assert view["port"] == port
    assert view["published"] + view["dropped"] >= len(messages)
    assert view["published"] >= len(messages)
