//! End-to-end tests of `fsg-cli convert`, `fsg-cli sim`, the TOML configuration, the support
//! grid in results.mcap and the segment-map file.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use fsg_io::mcap::{list_topics, McapOptions, McapReader};
use fsg_io::record::LogRecord;

mod common;
use common::{flaser_line, read, s, summary, tmp, BIN};

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> Output {
    let out = run(args);
    assert!(
        out.status.success(),
        "fsg-cli {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A CARMEN log (old-style FLASER lines with odometry, plus ODOM lines between them) of a
/// simulator run: words in mm as metres, error codes as the cm-mode code 81.83 m that classic
/// logs carry.
fn write_sim_carmen(path: &Path, frames: usize) {
    let sc = fsg_sim::Scenario::preset("corridor-people").unwrap();
    let mut sim = fsg_sim::Simulator::try_new(sc, 5).unwrap();
    let mut frame = fsg_sim::Frame::with_capacity(361);
    let mut text = String::from("# simulated CARMEN log\n");
    let mut n = 0;
    let mut last: Option<(f64, fsg_core::Pose2)> = None;
    while n < frames && sim.next_frame(&mut frame) {
        let t = 1000.0 + frame.stamp;
        let o = frame.odometry;
        if let Some((tl, pl)) = last {
            // An ODOM record half-way, as CARMEN logs interleave them.
            let _ = writeln!(
                text,
                "ODOM {:.6} {:.6} {:.6} 0.1 0.0 0.0 {:.6} nohost {:.6}",
                0.5 * (pl.x + o.x),
                0.5 * (pl.y + o.y),
                pl.phi,
                0.5 * (tl + t),
                0.5 * (tl + t) - 1000.0
            );
        }
        let _ = writeln!(text, "{}", flaser_line(&frame.words, &o, t));
        last = Some((t, o));
        n += 1;
    }
    std::fs::write(path, text).unwrap();
}

/// Replays `log` into `out` with the simulator's range mode.
fn replay(log: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["replay", s(log), "--out", s(out), "--quiet"];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn converted_carmen_log_replays_to_the_same_trajectory_bit_for_bit() {
    let d = tmp("cs-convert");
    let clf = d.join("sim.clf");
    write_sim_carmen(&clf, 300);
    let mcap = d.join("sim.mcap");
    ok(&["convert", s(&clf), s(&mcap)]);
    let topics: Vec<String> = list_topics(&mcap)
        .unwrap()
        .into_iter()
        .map(|t| t.topic)
        .collect();
    for t in ["/scan", "/odom", "/tf", "/tf_static"] {
        assert!(topics.iter().any(|x| x == t), "{t} missing: {topics:?}");
    }
    let (a, b) = (d.join("clf"), d.join("mcap"));
    for (log, out) in [(&clf, &a), (&mcap, &b)] {
        let r = replay(log, out, &["--range-mode", "8m"]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    assert_eq!(summary(&a)["scans"], 300);
    assert_eq!(
        read(&a.join("trajectory.tum")),
        read(&b.join("trajectory.tum"))
    );
    assert_eq!(read(&a.join("odometry.tum")), read(&b.join("odometry.tum")));
    // The explicit --range-mode is taken silently; a configuration file whose range mode cannot
    // hold the log's ranges (CARMEN's 81.83 m limit, the file's 8 m mode) gets a warning.
    assert!(
        !String::from_utf8_lossy(&replay(&clf, &a, &["--range-mode", "8m"]).stderr)
            .contains("warning")
    );
    let cfg = d.join("c.toml");
    std::fs::write(&cfg, "[sensor]\nrange_mode = \"mm8\"\n").unwrap();
    let r = replay(&clf, &d.join("cfg"), &["--config", s(&cfg)]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("warning"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    // The FLASER odometry is used, the ODOM lines are left out: the estimate moved.
    let fin = summary(&a)["final_pose"][0].as_f64().unwrap();
    assert!(fin > 1.0, "final x {fin}");
}

/// A log of the shared data converted to MCAP and both replayed: the trajectories, bit for
/// bit, and the CARMEN replay's summary; None (with a message) when the data is absent.
fn converted_replays_alike(name: &str) -> Option<serde_json::Value> {
    let base = std::env::var_os("FSG_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let clf = base.join(format!("data/{name}/{name}.clf.bz2"));
    if !clf.exists() {
        eprintln!(
            "SKIPPED: {} not found (the shared reference data is absent)",
            clf.display()
        );
        return None;
    }
    let d = tmp(&format!("cs-{name}"));
    let mcap = d.join(format!("{name}.mcap"));
    ok(&["convert", s(&clf), s(&mcap)]);
    let (a, b) = (d.join("clf"), d.join("mcap"));
    for (log, out) in [(&clf, &a), (&mcap, &b)] {
        let r = replay(log, out, &[]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    assert!(read(&a.join("trajectory.tum")) == read(&b.join("trajectory.tum")));
    Some(summary(&a))
}

/// The Intel log: its scans' held odometry stays (its stamps are receive times), the
/// converted log gives the CARMEN trajectory to the bit. About 35 s in release mode.
#[test]
fn converted_intel_log_replays_to_the_carmen_trajectory() {
    let Some(sum) = converted_replays_alike("intel") else {
        return;
    };
    assert_eq!(sum["scans"], 13631);
    assert_eq!(sum["odometry_timing"]["retimed"], false);
}

/// The ACES log: its scans' held odometry is re-timed to their stamps, and the converted log
/// (which carries the ODOM lines instead) gives the same trajectory to the bit. About 15 s in
/// release mode.
#[test]
fn converted_aces_log_replays_to_the_re_timed_carmen_trajectory() {
    let Some(sum) = converted_replays_alike("aces") else {
        return;
    };
    assert_eq!(sum["scans"], 7374);
    assert_eq!(sum["odometry_timing"]["retimed"], true, "{sum}");
}

#[test]
fn sim_log_replays_and_carries_ground_truth() {
    let d = tmp("cs-sim");
    let log = d.join("run.mcap");
    ok(&[
        "sim",
        "corridor-people",
        s(&log),
        "--seed",
        "2",
        "--scans",
        "400",
    ]);
    let topics = list_topics(&log).unwrap();
    let find = |t: &str| {
        topics
            .iter()
            .find(|x| x.topic == t)
            .unwrap_or_else(|| panic!("{t}: {topics:?}"))
    };
    assert_eq!(find("/scan").schema, "sensor_msgs/msg/LaserScan");
    assert_eq!(find("/scan").messages, Some(400));
    assert_eq!(find("/ground_truth/odom").schema, "nav_msgs/msg/Odometry");
    assert_eq!(
        find("/ground_truth/walls").schema,
        "visualization_msgs/msg/MarkerArray"
    );
    find("/tf");
    find("/tf_static");
    // Ground truth read back through the reader.
    let opts = McapOptions {
        odom_topic: Some("/ground_truth/odom".into()),
        ..McapOptions::default()
    };
    let truth: Vec<(f64, fsg_core::Pose2)> = McapReader::open(&log, opts)
        .unwrap()
        .filter_map(|r| match r.unwrap() {
            LogRecord::Odometry(o) => Some((o.stamp, o.pose)),
            LogRecord::Scan(_) => None,
        })
        .collect();
    assert_eq!(truth.len(), 400);
    let out = d.join("out");
    let r = replay(&log, &out, &["--range-mode", "8m"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let sm = summary(&out);
    assert_eq!(sm["scans"], 400);
    assert!(sm["map_segments"].as_u64().unwrap() > 3, "{sm}");
    // The estimate, in the frame of the first pose, against the truth in the same frame.
    let est = fsg_io::tum::read_tum(std::io::BufReader::new(
        std::fs::File::open(out.join("trajectory.tum")).unwrap(),
    ))
    .unwrap();
    assert_eq!(est.len(), 400);
    let o = truth[0].1;
    let last = est.last().unwrap();
    let (tt, tp) = truth
        .iter()
        .find(|(t, _)| (t - last.stamp).abs() < 1e-6)
        .unwrap();
    let true_rel = o.between(tp);
    let err = (true_rel.x - last.pose.x).hypot(true_rel.y - last.pose.y);
    let travelled = true_rel.x.hypot(true_rel.y);
    assert!(travelled > 3.0, "{travelled} m at {tt}");
    assert!(
        err < 0.05 * travelled,
        "final error {err} m over {travelled} m"
    );
    // Without --range-mode the replay infers the mode from the LaserScan's range_max (8 m
    // here) and gives the same run.
    let inferred = d.join("inferred");
    let r = replay(&log, &inferred, &[]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(
        read(&inferred.join("trajectory.tum")),
        read(&out.join("trajectory.tum"))
    );
    assert!(read(&inferred.join("config.toml")).contains("range_mode = \"mm8\""));
}

#[test]
fn configuration_round_trips_through_the_results_folder() {
    let d = tmp("cs-config");
    let log = d.join("run.mcap");
    ok(&["sim", "corridor-people", s(&log), "--scans", "200"]);
    let first = d.join("first");
    let r = replay(
        &log,
        &first,
        &["--range-mode", "8m", "--feature-every", "8"],
    );
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let cfg = first.join("config.toml");
    let text = read(&cfg);
    assert!(text.contains("schedule = { every_scans = 8 }"), "{text}");
    assert!(text.contains("range_mode = \"mm8\""), "{text}");
    // The folder's config.toml repeats the run exactly.
    let second = d.join("second");
    let r = replay(&log, &second, &["--config", s(&cfg)]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(
        read(&first.join("trajectory.tum")),
        read(&second.join("trajectory.tum"))
    );
    // The settings are the same; the header's notes say what the first run measured (the
    // range noise), which a run from a file takes as given.
    let settings = |t: &str| -> Vec<String> {
        t.lines()
            .filter(|l| !l.starts_with('#'))
            .map(str::to_owned)
            .collect()
    };
    assert_eq!(
        settings(&text),
        settings(&read(&second.join("config.toml")))
    );
    // `fsg-cli config` prints loadable defaults.
    let defaults = d.join("defaults.toml");
    std::fs::write(&defaults, ok(&["config"]).stdout).unwrap();
    let third = d.join("third");
    let r = replay(
        &log,
        &third,
        &["--config", s(&defaults), "--range-mode", "8m"],
    );
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    // A misspelt key is named; a bad value names the parameter; --mode with --config refused.
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "[wlsm]\nmax_iteration = 3\n").unwrap();
    let r = replay(&log, &d.join("x"), &["--config", s(&bad)]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("max_iteration") && err.contains("bad.toml"),
        "{err}"
    );
    std::fs::write(&bad, "[ekf]\nic_probability = 1.5\n").unwrap();
    let r = replay(&log, &d.join("x"), &["--config", s(&bad)]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("ekf.ic_probability"),
        "{err}"
    );
    let r = replay(
        &log,
        &d.join("x"),
        &["--config", s(&defaults), "--mode", "paper"],
    );
    assert!(!r.status.success());
}

#[test]
fn results_hold_the_support_grid_and_a_loadable_segment_map() {
    let d = tmp("cs-grid");
    let log = d.join("run.mcap");
    ok(&["sim", "corridor-people", s(&log), "--scans", "300"]);
    let out = d.join("out");
    let r = replay(&log, &out, &["--range-mode", "8m"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let topics = list_topics(&out.join("results.mcap")).unwrap();
    let fsg = topics
        .iter()
        .find(|t| t.topic == "/fsg")
        .expect("/fsg in results.mcap");
    assert_eq!(fsg.schema, "nav_msgs/msg/OccupancyGrid");
    // 300 scans at 37.5 Hz: 8 s, snapshots every 5 s and at the end.
    assert!(fsg.messages.unwrap() >= 2, "{fsg:?}");
    let map = fsg_io::segmap::load_segment_map(&out.join("map.json")).unwrap();
    assert_eq!(map.frame, "map");
    assert_eq!(
        map.segments.len() as u64,
        summary(&out)["map_segments"].as_u64().unwrap()
    );
    assert!(map.segments.iter().all(|s| s.covariance[(0, 0)] > 0.0));
}
