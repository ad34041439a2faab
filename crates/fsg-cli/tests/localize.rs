//! `--localize`: a simulator run mapped by `demo`, then another seed localized on its map
//! folder by `demo`, by `replay` of the run written as MCAP, and live by `run` on the emulated
//! LMS 200 (no odometry).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{run_bounded, s, summary, tmp, Guard, BIN};

fn ok(args: &[&str]) {
    let out = run_bounded(args, Duration::from_secs(300));
    assert!(
        out.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_map_folder_is_localized_on_from_demo_replay_and_run() {
    let d = tmp("localize");
    let map = d.join("map");
    ok(&["demo", "--scenario", "office-loops", "--out", s(&map)]);
    let m = summary(&map);
    assert!(m["scans"].as_u64().unwrap() > 2000);

    // demo --localize: another seed, with its truth.
    let l1 = d.join("l1");
    ok(&[
        "demo",
        "--scenario",
        "office-loops",
        "--seed",
        "2",
        "--localize",
        s(&map),
        "--out",
        s(&l1),
    ]);
    let s1 = summary(&l1);
    assert!(
        s1["localize"]["first_relocalized_s"].as_f64().unwrap() <= 2.0,
        "{s1}"
    );
    assert_eq!(s1["localize"]["losses"], 0);
    let ate = s1["truth"]["trajectory_error"]["rms_translation_m"]
        .as_f64()
        .unwrap();
    assert!(ate <= 0.02, "ATE {ate}");

    // replay --localize of the same run as a ROS 2 MCAP log: the same poses.
    let log = d.join("run2.mcap");
    ok(&["sim", "office-loops", s(&log), "--seed", "2"]);
    let l2 = d.join("l2");
    ok(&[
        "replay",
        s(&log),
        "--localize",
        s(&map),
        "--out",
        s(&l2),
        "--quiet",
    ]);
    let s2 = summary(&l2);
    assert_eq!(
        s2["localize"]["localized_scans"],
        s1["localize"]["localized_scans"]
    );
    let csv = std::fs::read_to_string(l2.join("localization.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + s2["localize"]["scans"].as_u64().unwrap() as usize
    );
    assert!(csv.lines().nth(1).unwrap().contains(",lost,"));

    // Not a map folder: a clear error.
    let out = run_bounded(
        &[
            "replay",
            s(&log),
            "--localize",
            s(&d),
            "--out",
            s(&d.join("l3")),
        ],
        Duration::from_secs(60),
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not a map folder"), "{err}");

    // run --localize on the emulated LMS 200 of the mapped world (its scans, no odometry).
    let cmap = d.join("cmap");
    ok(&["demo", "--out", s(&cmap)]);
    let mut emu = Command::new(BIN)
        .args([
            "emulate",
            "--world",
            "corridor-people",
            "--world-seed",
            "2",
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
    let live = d.join("live");
    ok(&[
        "run",
        "--port",
        &port,
        "--baud",
        "500000",
        "--max-scans",
        "300",
        "--localize",
        s(&cmap),
        "--out",
        s(&live),
        "--quiet",
    ]);
    let s3 = summary(&live);
    assert_eq!(s3["live"]["scans_fed"], 300, "{s3}");
    assert!(
        s3["localize"]["relocalizations"].as_u64().unwrap() >= 1,
        "{s3}"
    );
    assert!(
        s3["localize"]["localized_scans"].as_u64().unwrap() >= 200,
        "{s3}"
    );
}
