//! MCAP: CDR byte layouts of formats.md §2, write-then-read round trips, topic selection,
//! ROS 1 and Foxglove inputs, and truncated or corrupt files.

mod common;

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use fsg_core::Pose2;
use fsg_io::mcap::cdr::Writer as Cdr;
use fsg_io::mcap::msgs::{
    encode_tf, Header, LaserScan, LineListMarker, MarkerArray, OccupancyGrid, Odometry,
    Path as PathMsg, Time, Transform,
};
use fsg_io::mcap::{
    list_topics, scan_angle, schemas, McapErrorKind, McapOptions, McapReader, McapWriter,
    WriterOptions,
};
use fsg_io::{open_log, LogRecord, OpenOptions, ScanRecord, StampedPose};
use nalgebra::{Matrix3, Vector2};

fn scan(stamp: f64, n: usize, frame: &str) -> LaserScan {
    LaserScan {
        header: Header {
            stamp: Time::from_secs(stamp),
            frame_id: frame.into(),
        },
        angle_min: -std::f32::consts::FRAC_PI_2,
        angle_max: std::f32::consts::FRAC_PI_2,
        angle_increment: 0.5f32.to_radians(),
        time_increment: 0.0,
        scan_time: 0.2131,
        range_min: 0.0,
        range_max: 8.0,
        ranges: (0..n).map(|i| 1.0 + i as f32 * 0.01).collect(),
        intensities: vec![],
    }
}

fn odom(stamp: f64, x: f64) -> Odometry {
    Odometry {
        header: Header {
            stamp: Time::from_secs(stamp),
            frame_id: "odom".into(),
        },
        child_frame_id: "base_link".into(),
        pose: Pose2::new(x, 0.5 * x, 0.1 * x),
        covariance: Matrix3::new(0.01, 0.001, 0.002, 0.001, 0.02, 0.003, 0.002, 0.003, 0.004),
        twist: [0.3, 0.0, 0.05],
        twist_covariance: Matrix3::zeros(),
    }
}

fn tf(stamp: f64, parent: &str, child: &str, pose: Pose2) -> Transform {
    Transform {
        header: Header {
            stamp: Time::from_secs(stamp),
            frame_id: parent.into(),
        },
        child_frame_id: child.into(),
        pose,
    }
}

#[test]
fn cdr_layouts_match_the_worked_examples() {
    // formats.md §2.3: 361 ranges of 1.0 → 1504 bytes.
    let mut s = scan(1_700_000_000.0, 361, "laser");
    s.ranges = vec![1.0; 361];
    s.range_max = 8.0;
    let mut w = Cdr::new();
    s.encode(&mut w);
    let b = w.bytes();
    assert_eq!(b.len(), 1504);
    let head: [u8; 36] = [
        0, 1, 0, 0, 0x00, 0xf1, 0x53, 0x65, 0, 0, 0, 0, 6, 0, 0, 0, b'l', b'a', b's', b'e', b'r',
        0, 0, 0, 0xdb, 0x0f, 0xc9, 0xbf, 0xdb, 0x0f, 0xc9, 0x3f, 0x35, 0xfa, 0x0e, 0x3c,
    ];
    assert_eq!(&b[..36], &head);
    assert_eq!(&b[40..44], &[0xe3, 0x36, 0x5a, 0x3e]); // scan_time 0.2131
    assert_eq!(&b[48..56], &[0, 0, 0, 0x41, 0x69, 0x01, 0, 0]); // range_max 8, N = 361
    assert_eq!(&b[b.len() - 8..], &[0, 0, 0x80, 0x3f, 0, 0, 0, 0]);
    // The decoder reads it back exactly.
    assert_eq!(LaserScan::decode(b, false).unwrap(), s);

    // §2.4: Odometry with "odom" / "base_link" → 724 bytes, position at payload 40.
    let o = odom(1.0, 2.0);
    o.encode(&mut w);
    let b = w.bytes().to_vec();
    assert_eq!(b.len(), 724);
    assert_eq!(&b[4 + 20..4 + 24], &[10, 0, 0, 0]);
    assert_eq!(f64::from_le_bytes(b[44..52].try_into().unwrap()), 2.0);
    // Covariance index 1 is Σxy, 5 is Σxθ, 35 is Σθθ.
    let cov = |i: usize| f64::from_le_bytes(b[4 + 96 + 8 * i..4 + 104 + 8 * i].try_into().unwrap());
    assert_eq!(
        (cov(0), cov(1), cov(5), cov(7), cov(35), cov(14)),
        (0.01, 0.001, 0.002, 0.02, 0.004, 0.0)
    );
    let back = Odometry::decode(&b, false).unwrap();
    assert_eq!(back.covariance, o.covariance);
    assert!((back.pose.phi - o.pose.phi).abs() < 1e-15);

    // §2.5: one transform map→odom → 92 bytes, translation at payload 32.
    encode_tf(&[tf(1.0, "map", "odom", Pose2::new(3.0, 0.0, 0.0))], &mut w);
    let b = w.bytes();
    assert_eq!(b.len(), 92);
    assert_eq!(f64::from_le_bytes(b[36..44].try_into().unwrap()), 3.0);

    // Truncated messages are typed errors.
    for cut in [0, 3, 10, 30, 100, 1000] {
        let s2 = scan(1.0, 361, "laser");
        s2.encode(&mut w);
        assert!(LaserScan::decode(&w.bytes()[..cut], false).is_err());
    }
}

#[test]
fn schema_texts_follow_the_rules() {
    let sep = "=".repeat(80);
    for (name, text) in schemas::ALL {
        let mut seen = std::collections::BTreeSet::new();
        let parts: Vec<&str> = text.split(&format!("{sep}\n")).collect();
        for p in &parts[1..] {
            let first = p.lines().next().unwrap();
            assert!(
                first.starts_with("MSG: ") && !first.contains("/msg/"),
                "{name}: {first}"
            );
            assert!(seen.insert(first.to_owned()), "{name}: {first} twice");
        }
        // Every referenced non-primitive type is defined.
        for line in text.lines() {
            let ty = line.split_whitespace().next().unwrap_or("");
            let ty = ty.split('[').next().unwrap();
            if ty.contains('/') && !line.starts_with("MSG:") {
                assert!(seen.contains(&format!("MSG: {ty}")), "{name}: {ty} missing");
            }
        }
        assert!(text.contains("MSG: builtin_interfaces/Time"), "{name}");
    }
}

fn write_sample(path: &Path) -> (Vec<LaserScan>, Vec<Odometry>) {
    let mut w = McapWriter::create(path, &WriterOptions::default()).unwrap();
    w.write_tf(
        &[tf(100.0, "base_link", "laser", Pose2::new(0.2, 0.0, 0.0))],
        true,
    )
    .unwrap();
    let (mut scans, mut odoms) = (vec![], vec![]);
    for i in 0..50 {
        let t = 100.0 + i as f64 * 0.1;
        let s = scan(t, 181, "laser");
        let o = odom(t, i as f64 * 0.05);
        w.write_odometry("/odom", &o).unwrap();
        w.write_scan("/scan", &s).unwrap();
        w.write_tf(
            &[
                tf(t, "map", "odom", Pose2::IDENTITY),
                tf(t, "odom", "base_link", o.pose),
            ],
            false,
        )
        .unwrap();
        let h = Header {
            stamp: Time::from_secs(t),
            frame_id: "map".into(),
        };
        w.write_odometry("/slam/pose", &o).unwrap();
        w.write_path(
            "/slam/path",
            &PathMsg {
                header: h.clone(),
                poses: vec![StampedPose::new(t, o.pose)],
            },
        )
        .unwrap();
        w.write_markers(
            "/map_segments",
            &MarkerArray {
                header: h.clone(),
                markers: vec![
                    LineListMarker {
                        ns: "segments".into(),
                        id: 0,
                        delete_all: true,
                        width: 0.05,
                        color: [1.0, 0.0, 0.0, 1.0],
                        segments: vec![],
                    },
                    LineListMarker {
                        ns: "segments".into(),
                        id: 1,
                        delete_all: false,
                        width: 0.05,
                        color: [1.0, 0.0, 0.0, 1.0],
                        segments: vec![(Vector2::new(0.0, 0.0), Vector2::new(1.0, 2.0))],
                    },
                ],
            },
        )
        .unwrap();
        w.write_grid(
            "/fsg",
            &OccupancyGrid {
                header: h,
                resolution: 0.1,
                width: 3,
                height: 2,
                origin: Pose2::new(-0.15, -0.1, 0.0),
                data: vec![-1, 0, 100, 50, 0, -1],
            },
        )
        .unwrap();
        scans.push(s);
        odoms.push(o);
    }
    assert!(matches!(
        w.write_scan("/odom", &scans[0]).unwrap_err().kind,
        McapErrorKind::TopicTypeClash { .. }
    ));
    w.finish().unwrap();
    (scans, odoms)
}

#[test]
fn written_files_read_back() {
    let dir = common::temp_dir("mcap-roundtrip");
    let path = dir.join("out.mcap");
    let (scans, odoms) = write_sample(&path);
    // For the Python-side check (tests/py/check_mcap.py).
    if let Some(keep) = std::env::var_os("FSG_IO_KEEP_MCAP") {
        std::fs::copy(&path, keep).unwrap();
    }

    let topics = list_topics(&path).unwrap();
    let names: Vec<&str> = topics.iter().map(|t| t.topic.as_str()).collect();
    assert_eq!(
        names,
        [
            "/fsg",
            "/map_segments",
            "/odom",
            "/scan",
            "/slam/path",
            "/slam/pose",
            "/tf",
            "/tf_static"
        ]
    );
    assert!(topics
        .iter()
        .all(|t| t.messages == Some(if t.topic == "/tf_static" { 1 } else { 50 })));

    // Two Odometry topics: "/odom" is preferred.
    let reader = McapReader::open(&path, McapOptions::default()).unwrap();
    assert_eq!(reader.selection().scan.topic, "/scan");
    assert_eq!(reader.selection().odom.as_ref().unwrap().topic, "/odom");
    let recs: Vec<LogRecord> = reader.map(|r| r.unwrap()).collect();
    assert_eq!(recs.len(), 100);
    let got_scans: Vec<&ScanRecord> = recs
        .iter()
        .filter_map(|r| {
            if let LogRecord::Scan(s) = r {
                Some(s)
            } else {
                None
            }
        })
        .collect();
    assert_eq!(got_scans.len(), 50);
    for (g, s) in got_scans.iter().zip(&scans) {
        assert_eq!(g.ranges, s.ranges);
        assert_eq!(g.stamp, s.header.stamp.as_secs());
        // An f32 LMS raster step reads as the exact f64 step (scan_angle).
        assert_eq!(g.angle_increment, scan_angle(s.angle_increment));
        assert_eq!(g.angle_increment, 0.5f64.to_radians());
        // base_link → laser from /tf_static.
        assert_eq!(g.laser_offset, Pose2::new(0.2, 0.0, 0.0));
        // REP 117: range_max itself is valid, anything above is not.
        assert!(g.is_valid_range(8.0) && !g.is_valid_range(8.001));
    }
    let mut k = 0;
    for r in &recs {
        if let LogRecord::Odometry(o) = r {
            assert_eq!(o.pose.x, odoms[k].pose.x);
            assert_eq!(o.covariance, Some(odoms[k].covariance));
            assert_eq!(o.tv, Some(0.3));
            k += 1;
        }
    }
    assert_eq!(k, 50);
    // Log-time order, odometry before the scan of the same stamp (file order breaks ties).
    assert!(recs.windows(2).all(|w| w[0].stamp() <= w[1].stamp()));

    // Odometry from /tf when asked for, and the generic entry point.
    let opts = OpenOptions {
        mcap: McapOptions {
            odom_topic: Some("/tf".into()),
            ..McapOptions::default()
        },
        ..OpenOptions::default()
    };
    let mut log = open_log(&path, &opts).unwrap();
    let n_odom = log
        .by_ref()
        .filter(|r| matches!(r, Ok(LogRecord::Odometry(_))))
        .count();
    assert_eq!(n_odom, 50);
    assert_eq!(log.summary().scans, 50);
    // The content decides, not the name: an MCAP file named like a CARMEN log reads as MCAP.
    let renamed = dir.join("out.clf");
    std::fs::copy(&path, &renamed).unwrap();
    let n_scans = open_log(&renamed, &opts)
        .unwrap()
        .filter(|r| matches!(r, Ok(LogRecord::Scan(_))))
        .count();
    assert_eq!(n_scans, 50);

    // A rosbag2 directory with the file inside reads the same.
    let bag = dir.join("bag");
    std::fs::create_dir_all(&bag).unwrap();
    std::fs::copy(&path, bag.join("bag_0.mcap")).unwrap();
    assert_eq!(
        McapReader::open(&bag, McapOptions::default())
            .unwrap()
            .count(),
        100
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn topic_selection_errors_list_the_topics() {
    let dir = common::temp_dir("mcap-topics");
    let path = dir.join("two.mcap");
    let mut w = McapWriter::create(&path, &WriterOptions::default()).unwrap();
    w.write_scan("/front", &scan(1.0, 10, "front")).unwrap();
    w.write_scan("/rear", &scan(1.0, 10, "rear")).unwrap();
    w.write_odometry("/a", &odom(1.0, 0.0)).unwrap();
    w.write_odometry("/b", &odom(1.0, 0.0)).unwrap();
    w.finish().unwrap();

    let e = McapReader::open(&path, McapOptions::default())
        .err()
        .unwrap();
    assert!(matches!(e.kind, McapErrorKind::AmbiguousScanTopic(_)));
    let msg = e.to_string();
    assert!(
        msg.contains("two.mcap") && msg.contains("--scan-topic"),
        "{msg}"
    );
    assert!(
        msg.contains("/front  sensor_msgs/msg/LaserScan (cdr, 1 messages)"),
        "{msg}"
    );

    let mut o = McapOptions {
        scan_topic: Some("/rear".into()),
        ..McapOptions::default()
    };
    let e = McapReader::open(&path, o.clone()).err().unwrap();
    assert!(
        matches!(e.kind, McapErrorKind::AmbiguousOdomTopic(_)),
        "{e}"
    );
    o.odom_topic = Some("/b".into());
    let r = McapReader::open(&path, o.clone()).unwrap();
    assert_eq!(r.count(), 2);
    o.scan_topic = Some("/nope".into());
    let e = McapReader::open(&path, o.clone()).err().unwrap();
    assert!(matches!(e.kind, McapErrorKind::TopicNotFound { .. }), "{e}");
    o.scan_topic = Some("/a".into());
    let e = McapReader::open(&path, o).err().unwrap();
    assert!(matches!(e.kind, McapErrorKind::UnsupportedTopic(_)), "{e}");

    let path2 = dir.join("none.mcap");
    let mut w = McapWriter::create(&path2, &WriterOptions::default()).unwrap();
    w.write_odometry("/odom", &odom(1.0, 0.0)).unwrap();
    w.finish().unwrap();
    let e = McapReader::open(&path2, McapOptions::default())
        .err()
        .unwrap();
    assert!(matches!(e.kind, McapErrorKind::NoScanTopic(_)));
    assert!(
        e.to_string().contains("/odom  nav_msgs/msg/Odometry"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn truncated_and_corrupt_files_yield_what_was_read_then_an_error() {
    let dir = common::temp_dir("mcap-bad");
    let path = dir.join("good.mcap");
    // Uncompressed, small chunks: a cut loses only the tail.
    let mut w = McapWriter::create(
        &path,
        &WriterOptions {
            zstd: false,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    for i in 0..200 {
        w.write_scan("/scan", &scan(10.0 + i as f64 * 0.1, 361, "laser"))
            .unwrap();
    }
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();

    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let res: Vec<_> = McapReader::open(&cut, McapOptions::default())
        .unwrap()
        .collect();
    let ok = res.iter().filter(|r| r.is_ok()).count();
    assert!(ok > 0 && ok < 200, "{ok}");
    let last = res.last().unwrap().as_ref().unwrap_err();
    assert!(matches!(last.kind, McapErrorKind::Format { .. }), "{last}");
    assert!(last.to_string().contains("cut.mcap"));

    // Bytes overwritten in the middle: never a panic, and an error is reported.
    for (k, pos) in [bytes.len() / 3, bytes.len() / 2, 100]
        .into_iter()
        .enumerate()
    {
        let mut bad = bytes.clone();
        for b in &mut bad[pos..pos + 64] {
            *b ^= 0x5a;
        }
        let p = dir.join(format!("corrupt{k}.mcap"));
        std::fs::write(&p, &bad).unwrap();
        match McapReader::open(&p, McapOptions::default()) {
            Ok(r) => {
                let res: Vec<_> = r.collect();
                assert!(res.iter().any(|r| r.is_err()) || res.len() < 200);
            }
            Err(e) => assert!(e.to_string().contains(&format!("corrupt{k}.mcap"))),
        }
    }
    // A damaged record length (u64::MAX) past the middle: the mcap crate panicked on it before
    // the reader set a record length limit; now it is an error after what was read.
    let mut pos = 8usize;
    while pos < bytes.len() / 2 {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap());
        pos += 9 + len as usize;
    }
    let mut bad = bytes.clone();
    bad[pos + 1..pos + 9].copy_from_slice(&[0xff; 8]);
    let p = dir.join("length.mcap");
    std::fs::write(&p, &bad).unwrap();
    let res: Vec<_> = McapReader::open(&p, McapOptions::default())
        .unwrap()
        .collect();
    let ok = res.iter().filter(|r| r.is_ok()).count();
    assert!(ok > 0, "{ok}");
    let last = res.last().unwrap().as_ref().unwrap_err();
    assert!(last.to_string().contains("length.mcap"), "{last}");
    // The footer's summary offsets damaged too: the topic listing falls back, no panic.
    let n = bad.len();
    bad[n - 8 - 20..n - 8].copy_from_slice(&[0xff; 20]);
    std::fs::write(&p, &bad).unwrap();
    let _ = list_topics(&p);

    let e = McapReader::open(&dir.join("missing.mcap"), McapOptions::default())
        .err()
        .unwrap();
    assert!(matches!(
        e.kind,
        McapErrorKind::Io(std::io::ErrorKind::NotFound, _)
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A raw MCAP with one channel, written with the mcap crate directly.
fn raw_mcap(
    path: &Path,
    profile: &str,
    schema: (&str, &str, &[u8]),
    topic: &str,
    enc: &str,
    msgs: &[(u64, Vec<u8>)],
) {
    let f = std::fs::File::create(path).unwrap();
    let mut w = mcap::WriteOptions::new()
        .profile(profile)
        .create(BufWriter::new(f))
        .unwrap();
    let sid = w.add_schema(schema.0, schema.1, schema.2).unwrap();
    let cid = w.add_channel(sid, topic, enc, &BTreeMap::new()).unwrap();
    for (i, (t, d)) in msgs.iter().enumerate() {
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: i as u32,
                log_time: *t,
                publish_time: *t,
            },
            d,
        )
        .unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn ros1_laser_scans() {
    // formats.md §3: seq 7, stamp 1 s + 2 ns, frame "laser", no alignment, no NUL.
    let mut b: Vec<u8> = vec![7, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 5, 0, 0, 0];
    b.extend_from_slice(b"laser");
    for v in [-1.57f32, 1.57, 0.5f32.to_radians(), 0.0, 0.2, 0.1, 30.0] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&3u32.to_le_bytes());
    for v in [1.5f32, 31.0, 2.5] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&0u32.to_le_bytes());
    assert_eq!(&b[16..21], b"laser");
    assert_eq!(&b[21..25], &[0xc3, 0xf5, 0xc8, 0xbf]);
    let dir = common::temp_dir("mcap-ros1");
    let p = dir.join("ros1.mcap");
    let text = "Header header\nfloat32 angle_min\n...";
    raw_mcap(
        &p,
        "ros1",
        ("sensor_msgs/LaserScan", "ros1msg", text.as_bytes()),
        "/scan",
        "ros1",
        &[(1_000_000_002, b.clone())],
    );
    let recs: Vec<_> = McapReader::open(&p, McapOptions::default())
        .unwrap()
        .collect();
    assert_eq!(recs.len(), 1);
    let LogRecord::Scan(s) = recs[0].as_ref().unwrap() else {
        panic!()
    };
    assert_eq!(s.ranges, vec![1.5, 31.0, 2.5]);
    assert!((s.stamp - 1.000000002).abs() < 1e-12);
    assert_eq!(s.valid_count(), 2, "31 m is above range_max 30 m");
    let _ = std::fs::remove_dir_all(&dir);
}

fn pb_key(out: &mut Vec<u8>, field: u32, wire: u8) {
    pb_varint(out, u64::from(field << 3 | u32::from(wire)));
}
fn pb_varint(out: &mut Vec<u8>, mut v: u64) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}
fn pb_bytes(out: &mut Vec<u8>, field: u32, b: &[u8]) {
    pb_key(out, field, 2);
    pb_varint(out, b.len() as u64);
    out.extend_from_slice(b);
}

#[test]
fn foxglove_laser_scans() {
    let mut ts = vec![];
    pb_key(&mut ts, 1, 0);
    pb_varint(&mut ts, 5);
    pb_key(&mut ts, 2, 0);
    pb_varint(&mut ts, 500_000_000);
    // Pose: position (0.1, 0.2, 0), orientation yaw 0.3.
    let (mut pos, mut q, mut pose) = (vec![], vec![], vec![]);
    for (f, v) in [(1u32, 0.1f64), (2, 0.2)] {
        pb_key(&mut pos, f, 1);
        pos.extend_from_slice(&v.to_le_bytes());
    }
    for (f, v) in [(3u32, 0.15f64.sin()), (4, 0.15f64.cos())] {
        pb_key(&mut q, f, 1);
        q.extend_from_slice(&v.to_le_bytes());
    }
    pb_bytes(&mut pose, 1, &pos);
    pb_bytes(&mut pose, 2, &q);
    let mut m = vec![];
    pb_bytes(&mut m, 1, &ts);
    pb_bytes(&mut m, 2, b"laser");
    pb_bytes(&mut m, 3, &pose);
    for (f, v) in [(4u32, -1.0f64), (5, 1.0)] {
        pb_key(&mut m, f, 1);
        m.extend_from_slice(&v.to_le_bytes());
    }
    let ranges: Vec<u8> = [1.0f64, 2.0, 3.0, 4.0, 5.0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    pb_bytes(&mut m, 6, &ranges);
    pb_key(&mut m, 99, 0); // an unknown field is skipped
    pb_varint(&mut m, 1);
    let dir = common::temp_dir("mcap-foxglove");
    let p = dir.join("fox.mcap");
    raw_mcap(
        &p,
        "",
        ("foxglove.LaserScan", "protobuf", b"descriptor"),
        "/lidar",
        "protobuf",
        &[(5_500_000_000, m.clone())],
    );
    let recs: Vec<_> = McapReader::open(&p, McapOptions::default())
        .unwrap()
        .collect();
    let LogRecord::Scan(s) = recs[0].as_ref().unwrap() else {
        panic!()
    };
    assert_eq!(s.stamp, 5.5);
    assert_eq!(s.ranges, vec![1.0, 2.0, 3.0, 4.0, 5.0]);
    assert_eq!((s.angle_min, s.angle_increment), (-1.0, 0.5));
    assert!((s.laser_offset.x - 0.1).abs() < 1e-15 && (s.laser_offset.phi - 0.3).abs() < 1e-12);
    // A truncated message is an error for that message only.
    raw_mcap(
        &p,
        "",
        ("foxglove.LaserScan", "protobuf", b"d"),
        "/lidar",
        "protobuf",
        &[(1, m[..m.len() - 20].to_vec()), (2, m.clone())],
    );
    let recs: Vec<_> = McapReader::open(&p, McapOptions::default())
        .unwrap()
        .collect();
    assert_eq!(recs.len(), 2);
    assert!(matches!(
        recs[0].as_ref().unwrap_err().kind,
        McapErrorKind::Decode { .. }
    ));
    assert!(recs[1].is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn carmen_scans_convert_to_laser_scans_keeping_validity() {
    let text = "FLASER 5 1.00 81.83 81.91 81.82 2.0 0 0 0 0 0 0 976052857.337530 nohost 0.1\n";
    let recs: Vec<_> = fsg_io::carmen::CarmenReader::new(text.as_bytes(), Default::default())
        .unwrap()
        .collect();
    let LogRecord::Scan(c) = recs[0].as_ref().unwrap() else {
        panic!()
    };
    let ls = LaserScan::from_record(c, "laser");
    assert!(f64::from(ls.range_max) < 81.83 && ls.range_max >= 81.82);
    let dir = common::temp_dir("mcap-convert");
    let p = dir.join("conv.mcap");
    let mut w = McapWriter::create(&p, &WriterOptions::default()).unwrap();
    w.write_scan("/scan", &ls).unwrap();
    w.finish().unwrap();
    let back: Vec<_> = McapReader::open(&p, McapOptions::default())
        .unwrap()
        .collect();
    let LogRecord::Scan(m) = back[0].as_ref().unwrap() else {
        panic!()
    };
    assert_eq!(m.ranges, c.ranges);
    let valid = |s: &ScanRecord| {
        s.ranges
            .iter()
            .map(|&r| s.is_valid_range(r))
            .collect::<Vec<_>>()
    };
    assert_eq!(valid(m), valid(c));
    assert_eq!(valid(c), vec![true, false, false, true, true]);
    assert!((m.stamp - c.stamp).abs() < 1e-6);
    assert!((m.angle_increment - c.angle_increment).abs() < 1e-7);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A rosbag2 directory written by `rosbags` (tests/py/check_mcap.py --write DIR), when
/// `FSG_IO_PY_MCAP` names one.
#[test]
fn python_written_file() {
    let Some(dir) = std::env::var_os("FSG_IO_PY_MCAP") else {
        eprintln!("SKIPPED: FSG_IO_PY_MCAP not set (see tests/py/check_mcap.py)");
        return;
    };
    let recs: Vec<LogRecord> = McapReader::open(Path::new(&dir), McapOptions::default())
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(recs.len(), 40);
    let mut i = 0;
    for r in &recs {
        match r {
            LogRecord::Scan(s) => {
                assert_eq!(s.ranges.len(), 361);
                assert!(s.ranges.iter().all(|&v| v == 1.0 + i as f32));
                assert_eq!(s.stamp, 1_700_000_000.5 + i as f64);
                i += 1;
            }
            LogRecord::Odometry(o) => {
                assert!((o.pose.phi - 0.1 * i as f64).abs() < 1e-12);
                assert_eq!(o.covariance.unwrap()[(2, 2)], 0.02);
            }
        }
    }
    assert_eq!(i, 20);
}

#[test]
fn planar_poses_read_back_to_the_bit() {
    use fsg_io::mcap::msgs::planar_quaternion;
    // Headings over the whole circle, irregularly spaced: every one reads back exactly, with a
    // quaternion of unit norm to 1e-15.
    let mut misses = 0;
    for k in 0..20_000 {
        let phi =
            fsg_core::geometry::wrap_angle(-3.2 + k as f64 * 3.2e-4 + (k as f64).sin() * 1e-7);
        let (qz, qw) = planar_quaternion(phi);
        assert!((qz * qz + qw * qw - 1.0).abs() < 1e-15);
        let back = fsg_io::tum::quaternion_yaw(0.0, 0.0, qz, qw).unwrap();
        if Pose2::new(0.0, 0.0, back).phi != phi {
            misses += 1;
        }
    }
    assert_eq!(misses, 0);
    // Through an Odometry message.
    let pose = Pose2::new(1.0 / 3.0, -2.0 / 7.0, 2.0 / 3.0);
    let odom = Odometry {
        header: Header::default(),
        child_frame_id: "base_link".into(),
        pose,
        covariance: Matrix3::zeros(),
        twist: [0.0; 3],
        twist_covariance: Matrix3::zeros(),
    };
    let mut w = Cdr::new();
    odom.encode(&mut w);
    assert_eq!(Odometry::decode(w.bytes(), false).unwrap().pose, pose);
}

#[test]
fn lms_raster_angles_survive_f32() {
    for a in [
        -std::f64::consts::PI / 2.0,
        50f64.to_radians(),
        1f64.to_radians(),
        0.5f64.to_radians(),
        0.25f64.to_radians(),
    ] {
        assert_eq!(scan_angle(a as f32), a);
    }
    // Other angles keep their f32 value.
    let x = 0.3f32;
    assert_eq!(scan_angle(x), f64::from(x));
}
