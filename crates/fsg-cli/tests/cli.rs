//! End-to-end tests of the `fsg-cli` binary: live run on an emulated LMS 200 with faults,
//! record and replay, decode, ROS 2 MCAP replay, truncated input, the map picture.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use fsg_core::Pose2;
use fsg_io::mcap::msgs::{Header, LaserScan, Odometry, Time, Transform};
use fsg_io::mcap::{McapWriter, WriterOptions};
use fsg_io::record::{ScanRecord, ScanSource};
use nalgebra::Matrix3;
use serde_json::Value;

mod common;
use common::{b0h, run_bounded, summary, tmp, Guard, BIN};

fn tum_lines(p: &Path) -> usize {
    std::fs::read_to_string(p).unwrap().lines().count()
}

#[test]
fn live_run_on_faulty_emulator_then_replay_is_bit_identical() {
    let d = tmp("live");
    let mut emu = Command::new(BIN)
        .args([
            "emulate",
            "--scenario",
            "faulty",
            "--seed",
            "7",
            "--power-on-delay-ms",
            "100",
            "--duration",
            "60",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(emu.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let _emu = Guard(emu);
    let port = line.trim().to_owned();
    assert!(port.starts_with("/dev/"), "emulator printed {port:?}");
    let (rec, d1, d2) = (d.join("r.mcap"), d.join("d1"), d.join("d2"));
    let out = run_bounded(
        &[
            "run",
            "--port",
            &port,
            "--baud",
            "500000",
            "--max-scans",
            "300",
            "--record",
            rec.to_str().unwrap(),
            "--out",
            d1.to_str().unwrap(),
            "--quiet",
        ],
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&d1);
    let live = &s["live"];
    assert_eq!(live["scans_fed"], 300, "{live}");
    assert_eq!(live["end"], "max-scans");
    // The faulty scenario corrupts about 2 % of telegrams: some CRC errors, and the run went on.
    assert!(live["crc_errors"].as_u64().unwrap() > 0, "{live}");
    assert!(live["skipped_bytes"].as_u64().unwrap() > 0, "{live}");
    assert_eq!(s["scans"], 300);
    assert_eq!(tum_lines(&d1.join("trajectory.tum")), 300);
    assert!(s["map_segments"].as_u64().unwrap() > 0, "{s}");

    let out = run_bounded(
        &[
            "replay",
            rec.to_str().unwrap(),
            "--out",
            d2.to_str().unwrap(),
            "--quiet",
        ],
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "replay failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let a = std::fs::read(d1.join("trajectory.tum")).unwrap();
    let b = std::fs::read(d2.join("trajectory.tum")).unwrap();
    assert!(a == b, "replayed trajectory differs from the live one");
    assert_eq!(
        std::fs::read(d1.join("map.json")).unwrap(),
        std::fs::read(d2.join("map.json")).unwrap()
    );

    // A truncated recording: an error naming the file, and the results of what was read.
    let bytes = std::fs::read(&rec).unwrap();
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let d3 = d.join("d3");
    let out = run_bounded(
        &[
            "replay",
            cut.to_str().unwrap(),
            "--out",
            d3.to_str().unwrap(),
            "--quiet",
        ],
        Duration::from_secs(60),
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cut.mcap"), "{err}");
    let n = tum_lines(&d3.join("trajectory.tum"));
    assert!(n > 50 && n < 300, "{n} poses from the truncated recording");
    // What was read before the cut is the live run's beginning, pose for pose (the last one,
    // pending a feature scan that never came, may differ).
    let full = String::from_utf8(a).unwrap();
    let part = std::fs::read_to_string(d3.join("trajectory.tum")).unwrap();
    for (x, y) in part.lines().zip(full.lines()).take(n - 1) {
        assert_eq!(x, y);
    }
    assert!(summary(&d3)["scans"].as_u64().unwrap() as usize == n);
}

#[test]
fn decode_prints_json_lines_and_summary() {
    let d = tmp("decode");
    let values: Vec<u16> = (0..361).map(|i| 1000 + i as u16).collect();
    let mut cap = vec![0x06, 0x55, 0xAA, 0x13];
    cap.extend(b0h(&values));
    let mut bad = b0h(&values);
    bad[100] ^= 0x01; // CRC now fails
    cap.extend(bad);
    cap.extend(b0h(&values[..181]));
    let path = d.join("cap.bin");
    std::fs::write(&path, &cap).unwrap();
    let out = run_bounded(&["decode", path.to_str().unwrap()], Duration::from_secs(20));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let tel: Vec<&Value> = lines.iter().filter(|l| l["type"] == "telegram").collect();
    assert_eq!(tel.len(), 2);
    assert_eq!(tel[0]["name"], "measured_values");
    assert_eq!(tel[0]["fields"]["count"], 361);
    assert_eq!(tel[0]["fields"]["units"], "mm");
    assert_eq!(tel[0]["fields"]["min_m"], 1.0);
    assert_eq!(tel[0]["fields"]["max_m"], 1.36);
    assert_eq!(tel[1]["fields"]["count"], 181);
    assert_eq!(lines[0]["type"], "ack");
    assert!(lines.iter().any(|l| l["type"] == "crc_error"));
    let s = lines.last().unwrap();
    assert_eq!(s["type"], "summary");
    assert_eq!(s["telegrams"], 2);
    assert!(s["crc_errors"].as_u64().unwrap() >= 1);
    assert!(s["acks"].as_u64().unwrap() >= 1);
    assert_eq!(s["bytes"], cap.len());
    assert!(s["skipped_bytes"].as_u64().unwrap() >= 3);
}

/// A ROS 2 MCAP of the first `frames` scans of a simulated scenario (LaserScan on /scan,
/// nav_msgs/Odometry on /odom, /tf_static base_link → laser); returns the true poses (in the
/// frame of the first one) by stamp.
fn write_ros2_log(path: &Path, frames: usize) -> Vec<(f64, Pose2)> {
    let sc = fsg_sim::Scenario::preset("corridor-people").unwrap();
    let mount = sc.mount;
    let mut sim = fsg_sim::Simulator::try_new(sc, 3).unwrap();
    let mut frame = fsg_sim::Frame::with_capacity(361);
    let mut w = McapWriter::create(path, &WriterOptions::default()).unwrap();
    w.write_tf(
        &[Transform {
            header: Header {
                stamp: Time::from_secs(0.0),
                frame_id: "base_link".into(),
            },
            child_frame_id: "laser".into(),
            pose: mount,
        }],
        true,
    )
    .unwrap();
    let mut truth = Vec::new();
    let mut origin = None;
    while truth.len() < frames && sim.next_frame(&mut frame) {
        let o: Pose2 = *origin.get_or_insert(frame.true_pose);
        truth.push((frame.stamp, o.between(&frame.true_pose)));
        let ranges: Vec<f32> = frame
            .words
            .iter()
            .map(|&w| {
                let mm = w & 0x1FFF;
                if mm >= 0x1FF7 {
                    f32::NAN
                } else {
                    f32::from(mm) * 1e-3
                }
            })
            .collect();
        let rec = ScanRecord {
            stamp: frame.stamp,
            logger_stamp: None,
            source: ScanSource::McapChannel(0),
            angle_min: -std::f64::consts::FRAC_PI_2,
            angle_increment: 0.5f64.to_radians(),
            range_min: 0.0,
            range_max: 8.183,
            ranges,
            intensities: Vec::new(),
            laser_offset: mount,
            odom: None,
            logged_pose: None,
        };
        w.write_scan("/scan", &LaserScan::from_record(&rec, "laser"))
            .unwrap();
        w.write_odometry(
            "/odom",
            &Odometry {
                header: Header {
                    stamp: Time::from_secs(frame.stamp),
                    frame_id: "odom".into(),
                },
                child_frame_id: "base_link".into(),
                pose: frame.odometry,
                covariance: Matrix3::zeros(),
                twist: [0.0; 3],
                twist_covariance: Matrix3::zeros(),
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
    truth
}

#[test]
fn replay_of_a_ros2_mcap_follows_the_truth_and_survives_truncation() {
    let d = tmp("ros2");
    let log = d.join("sim.mcap");
    let truth = write_ros2_log(&log, 400);
    let out_dir = d.join("out");
    let out = run_bounded(
        &[
            "replay",
            log.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
            "--range-mode",
            "8m",
            "--quiet",
        ],
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out_dir);
    assert_eq!(s["scans"], 400, "{s}");
    // Every summary has the consistency score (docs/accuracy.md) and, with local maps, the
    // loop-edge counts.
    let c = &s["consistency"];
    let share = c["crisp_share"].as_f64().unwrap();
    assert!(share > 0.3 && share <= 1.0, "{c}");
    assert!(c["keyframes"].as_u64().unwrap() > 10, "{c}");
    if s.get("local_maps").is_some() {
        let l = &s["loop_edges"];
        let n = |k: &str| l[k].as_u64().unwrap();
        assert_eq!(n("proposed"), n("accepted") + n("rejected"), "{l}");
    }
    assert_eq!(tum_lines(&out_dir.join("trajectory.tum")), 400);
    assert_eq!(tum_lines(&out_dir.join("odometry.tum")), 400);
    // Against the truth (both in the frame of the first pose). The wheel odometry attached to
    // the scans (interpolated from /odom) must be the simulator's, which is nearly exact over
    // this stretch; the baseline follows it. The paper's system ignores it in favour of WLSM,
    // which drifts along this corridor (as in `fsg-cli demo`): only a loose bound for it.
    let t = truth.last().unwrap().1;
    let travelled = (t.x.powi(2) + t.y.powi(2)).sqrt();
    assert!(travelled > 2.0, "the robot moved {travelled} m");
    let final_error = |pose: &Value| {
        let p = pose.as_array().unwrap();
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        ((x - t.x).powi(2) + (y - t.y).powi(2)).sqrt()
    };
    let odo = std::fs::read_to_string(out_dir.join("odometry.tum")).unwrap();
    let last: Vec<f64> = odo
        .lines()
        .last()
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(last[0], truth.last().unwrap().0);
    let odo_err = ((last[1] - t.x).powi(2) + (last[2] - t.y).powi(2)).sqrt();
    assert!(odo_err < 0.02 * travelled, "odometry off by {odo_err} m");
    let e = final_error(&s["final_pose"]);
    assert!(
        e < 0.25 * travelled,
        "paper: final error {e} m after {travelled} m"
    );
    // The results MCAP: every topic, with the expected message counts.
    let topics = fsg_io::mcap::list_topics(&out_dir.join("results.mcap")).unwrap();
    let count = |name: &str| {
        topics
            .iter()
            .find(|t| t.topic == name)
            .and_then(|t| t.messages)
            .unwrap_or_else(|| panic!("no {name} in {topics:?}"))
    };
    assert_eq!(count("/scan"), 400);
    assert_eq!(count("/slam/pose"), 400);
    assert_eq!(count("/odom"), 400);
    assert_eq!(count("/tf"), 400);
    assert_eq!(count("/tf_static"), 1);
    assert_eq!(count("/slam/path"), 1);
    assert_eq!(count("/map_segments"), 1);
    assert_eq!(count("/scan_filtered"), s["ekf_steps"].as_u64().unwrap());
    let base = d.join("base");
    let out = run_bounded(
        &[
            "replay",
            log.to_str().unwrap(),
            "--out",
            base.to_str().unwrap(),
            "--range-mode",
            "8m",
            "--mode",
            "baseline",
            "--quiet",
        ],
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let e = final_error(&summary(&base)["final_pose"]);
    assert!(
        e < 0.02 * travelled + 0.05,
        "baseline: final error {e} m after {travelled} m"
    );

    // Truncated: an error naming the file, outputs for what was read.
    let bytes = std::fs::read(&log).unwrap();
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let cut_out = d.join("cut_out");
    let out = run_bounded(
        &[
            "replay",
            cut.to_str().unwrap(),
            "--out",
            cut_out.to_str().unwrap(),
            "--range-mode",
            "8m",
            "--quiet",
        ],
        Duration::from_secs(60),
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cut.mcap"), "{err}");
    let n = summary(&cut_out)["scans"].as_u64().unwrap();
    assert!(n > 0 && n < 400, "{n} scans from half a file");
    assert_eq!(tum_lines(&cut_out.join("trajectory.tum")) as u64, n);
    let map: Value =
        serde_json::from_str(&std::fs::read_to_string(cut_out.join("map.json")).unwrap()).unwrap();
    assert!(map["segments"].is_array());
}

#[test]
fn replay_names_the_topics_when_the_scan_topic_is_ambiguous() {
    let d = tmp("ambiguous");
    let log = d.join("two.mcap");
    let mut w = McapWriter::create(&log, &WriterOptions::default()).unwrap();
    let rec = ScanRecord {
        stamp: 1.0,
        logger_stamp: None,
        source: ScanSource::McapChannel(0),
        angle_min: -1.0,
        angle_increment: 0.01,
        range_min: 0.0,
        range_max: 8.0,
        ranges: vec![1.0; 201],
        intensities: Vec::new(),
        laser_offset: Pose2::IDENTITY,
        odom: None,
        logged_pose: None,
    };
    for topic in ["/front/scan", "/rear/scan"] {
        w.write_scan(topic, &LaserScan::from_record(&rec, "laser"))
            .unwrap();
    }
    w.finish().unwrap();
    let out = run_bounded(
        &[
            "replay",
            log.to_str().unwrap(),
            "--out",
            d.join("o").to_str().unwrap(),
        ],
        Duration::from_secs(20),
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/front/scan") && err.contains("/rear/scan"),
        "{err}"
    );
    let out = run_bounded(
        &[
            "replay",
            log.to_str().unwrap(),
            "--scan-topic",
            "/rear/scan",
            "--out",
            d.join("o").to_str().unwrap(),
            "--quiet",
        ],
        Duration::from_secs(20),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(summary(&d.join("o"))["scans"], 1);
}

/// `replay --faults --drop-every --stamp-jitter-ms` on a ROS 2 log: the scans left out, the
/// odometry faulted (a heading step of 0.3 rad persists to the end), the outputs on the logged
/// stamps, and what was done in summary.json.
#[test]
fn replay_injects_faults_and_perturbations_and_says_so() {
    let d = tmp("faults");
    let log = d.join("sim.mcap");
    let truth = write_ros2_log(&log, 300);
    let replay = |name: &str, extra: &[&str]| {
        let out_dir = d.join(name);
        let mut args = vec![
            "replay",
            log.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
            "--quiet",
        ];
        args.extend_from_slice(extra);
        let out = run_bounded(&args, Duration::from_secs(60));
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        out_dir
    };
    let clean = replay("clean", &[]);
    let faulted = replay(
        "faulted",
        &[
            "--faults",
            "heading0.3@2",
            "--drop-every",
            "10",
            "--stamp-jitter-ms",
            "1",
        ],
    );
    let s = summary(&faulted);
    assert_eq!(s["scans"], 270, "{s}");
    assert_eq!(s["perturbations"]["scans_dropped"], 30, "{s}");
    assert_eq!(s["faults"]["spec"], "heading0.3@2", "{s}");
    assert!(s["faults"]["odometry_poses_changed"][0].as_u64().unwrap() > 0);
    assert_eq!(s["range_mode"]["mode"], "mm8", "{s}");
    assert_eq!(s["range_mode"]["inferred"], true, "{s}");
    // Every output stamp is a logged one (the jitter only reaches the estimator).
    let stamps = |p: &Path| -> Vec<f64> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(|l| l.split_whitespace().next().unwrap().parse().unwrap())
            .collect()
    };
    let logged: Vec<f64> = truth.iter().map(|(t, _)| *t).collect();
    for name in ["trajectory.tum", "odometry.tum"] {
        for t in stamps(&faulted.join(name)) {
            assert!(
                logged.iter().any(|l| (l - t).abs() < 1e-9),
                "{name}: {t} is not a logged stamp"
            );
        }
    }
    // The odometry's heading at the last scan: 0.3 rad more than the clean run's there.
    let headings = |p: &Path| -> Vec<(f64, f64)> {
        std::fs::read_to_string(p.join("odometry.tum"))
            .unwrap()
            .lines()
            .map(|l| {
                let f: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
                // TUM: t x y z qx qy qz qw, a rotation about z.
                (f[0], 2.0 * f[6].atan2(f[7]))
            })
            .collect()
    };
    let (t, h) = *headings(&faulted).last().unwrap();
    let (_, h0) = *headings(&clean)
        .iter()
        .find(|(t0, _)| *t0 == t)
        .expect("the same scan in the clean run");
    let step = fsg_core::geometry::wrap_angle(h - h0);
    assert!((step - 0.3).abs() < 1e-6, "{step}");
}

/// The text elements of an SVG document (one per line, as the picture writes them).
fn svg_texts(svg: &str) -> Vec<String> {
    svg.lines()
        .filter(|l| l.starts_with("<text"))
        .filter_map(|l| l.split('>').nth(1))
        .filter_map(|t| t.strip_suffix("</text"))
        .map(str::to_owned)
        .collect()
}

#[test]
fn demo_picture_has_legend_and_scale_and_is_the_same_twice() {
    let d = tmp("picture");
    let run = |name: &str| {
        let out_dir = d.join(name);
        let out = run_bounded(
            &["demo", "--out", out_dir.to_str().unwrap()],
            Duration::from_secs(120),
        );
        assert!(
            out.status.success(),
            "demo failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        out_dir
    };
    let (a, b) = (run("a"), run("b"));
    for f in ["map.png", "map.svg"] {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{f} differs between two runs"
        );
    }
    let texts = svg_texts(&std::fs::read_to_string(a.join("map.svg")).unwrap());
    for label in [
        "map segments",
        "estimated path",
        "true walls",
        "occupied cells (5 cm grid)",
    ] {
        assert!(texts.iter().any(|t| t == label), "{label}: {texts:?}");
    }
    assert!(texts.iter().any(|t| t.starts_with("wheel odometry")));
    assert!(texts.iter().any(|t| t.starts_with("position 3-sigma")));
    // The corridor is 26 m long: a 5 m scale bar.
    assert!(texts.iter().any(|t| t == "5 m"), "{texts:?}");
    let png = tiny_skia::Pixmap::decode_png(&std::fs::read(a.join("map.png")).unwrap()).unwrap();
    assert_eq!(png.width(), 1200);
}
