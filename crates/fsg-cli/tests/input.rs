//! End-to-end tests of how `fsg-cli` takes its input and checks its outputs: logs from pipes
//! and FIFOs read whole, what was dropped or repaired reported (and `--strict`), output
//! folders checked before any work, the format told from the content, and `decode` on a
//! capture whose measuring mode it cannot know.

use std::io::Write as _;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;
use common::{b0h, flaser_line, read, run_bounded, s, summary, tmp, wait_bounded, BIN};

fn run(args: &[&str]) -> Output {
    run_bounded(args, Duration::from_secs(120))
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The lines of a CARMEN log of a simulator run, one old-style FLASER line (ranges in m,
/// error codes as the cm-mode 81.83 m, odometry in m and rad) per scan, stamps 1000 s + the
/// simulator's (s).
fn sim_carmen_lines(frames: usize) -> Vec<String> {
    let sc = fsg_sim::Scenario::preset("corridor-people").unwrap();
    let mut sim = fsg_sim::Simulator::try_new(sc, 5).unwrap();
    let mut frame = fsg_sim::Frame::with_capacity(361);
    let mut lines = vec!["# simulated CARMEN log".to_owned()];
    while lines.len() <= frames && sim.next_frame(&mut frame) {
        let t = 1000.0 + frame.stamp;
        lines.push(flaser_line(&frame.words, &frame.odometry, t));
    }
    lines
}

fn write_lines(path: &Path, lines: &[String]) {
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

/// `fsg-cli replay /dev/stdin --out OUT EXTRA…` with `bytes` written into its stdin.
#[cfg(unix)]
fn replay_piped(bytes: &[u8], out: &Path, extra: &[&str]) -> Output {
    let mut child = Command::new(BIN)
        .args(["replay", "/dev/stdin", "--out", s(out), "--quiet"])
        .args(extra)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let feed = bytes.to_vec();
    let writer = std::thread::spawn(move || {
        // A reader that stops early closes the pipe: the caller's checks tell.
        let _ = stdin.write_all(&feed);
    });
    let out = wait_bounded(child, Duration::from_secs(120));
    writer.join().unwrap();
    out
}

/// `fsg-cli replay FIFO --out OUT` with `bytes` written into a named FIFO in `dir`.
#[cfg(unix)]
fn replay_through_fifo(dir: &Path, bytes: &[u8], out: &Path) -> Output {
    let fifo = dir.join("log.fifo");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let child = Command::new(BIN)
        .args(["replay", s(&fifo), "--out", s(out), "--quiet"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let feed = bytes.to_vec();
    let writer = std::thread::spawn(move || {
        if let Ok(mut f) = std::fs::OpenOptions::new().write(true).open(&fifo) {
            let _ = f.write_all(&feed);
        }
    });
    let out = wait_bounded(child, Duration::from_secs(120));
    writer.join().unwrap();
    out
}

/// Replays `log` (of `scans` scans) from its file, from a pipe and from a FIFO: every scan
/// arrives and the three trajectories are equal bit for bit. Returns the log's bytes.
#[cfg(unix)]
fn replays_alike_from_file_pipe_and_fifo(dir: &Path, log: &Path, scans: u64) -> Vec<u8> {
    let bytes = std::fs::read(log).unwrap();
    // Larger than any read buffer, so that bytes read by a second open would be missed.
    assert!(bytes.len() > 1 << 18, "{}", bytes.len());
    let from_file = dir.join("file");
    ok(&run(&["replay", s(log), "--out", s(&from_file), "--quiet"]));
    let from_pipe = dir.join("pipe");
    ok(&replay_piped(&bytes, &from_pipe, &[]));
    let from_fifo = dir.join("fifo");
    ok(&replay_through_fifo(dir, &bytes, &from_fifo));
    let trajectory = read(&from_file.join("trajectory.tum"));
    for out in [&from_file, &from_pipe, &from_fifo] {
        assert_eq!(summary(out)["scans"], scans, "{}", out.display());
        assert_eq!(
            read(&out.join("trajectory.tum")),
            trajectory,
            "{}",
            out.display()
        );
    }
    bytes
}

/// A CARMEN log from a real pipe (`/dev/stdin`) and from a FIFO replays as from its file.
#[cfg(unix)]
#[test]
fn replay_from_a_pipe_and_a_fifo_reads_every_scan() {
    let d = tmp("in-pipe");
    let log = d.join("sim.clf");
    write_lines(&log, &sim_carmen_lines(300));
    replays_alike_from_file_pipe_and_fifo(&d, &log, 300);
}

/// An MCAP log from a pipe and from a FIFO (copied into a temporary file, its summary being at
/// the end) replays as from its file; `--faults spread`, which reads the log a second time, is
/// refused from a pipe with its reason.
#[cfg(unix)]
#[test]
fn mcap_replays_from_a_pipe_and_a_fifo_as_from_its_file() {
    let d = tmp("in-mcap-pipe");
    let log = d.join("sim.mcap");
    ok(&run(&[
        "sim",
        "corridor-people",
        s(&log),
        "--scans",
        "300",
        "--seed",
        "3",
    ]));
    let bytes = replays_alike_from_file_pipe_and_fifo(&d, &log, 300);
    let refused = replay_piped(&bytes, &d.join("spread"), &["--faults", "spread"]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("reads the log twice"), "{err}");
}

/// Corrupt lines, a non-finite pose, stamps that go back and repeat: each counted by kind in
/// summary.json and on stderr; `--strict` fails after writing the results.
#[test]
fn replay_reports_what_it_dropped_and_repaired() {
    let d = tmp("in-report");
    let mut lines = sim_carmen_lines(300);
    // 50 corrupt FLASER lines: a range that is not a number, or fields missing.
    for k in 0..50 {
        let i = 20 + 5 * k;
        lines[i] = if k % 2 == 0 {
            let mut f: Vec<&str> = lines[i].split(' ').collect();
            f[2] = "8x.83";
            f.join(" ")
        } else {
            lines[i].split(' ').take(100).collect::<Vec<_>>().join(" ")
        };
    }
    // Two scans whose pose is not finite.
    for i in [281, 283] {
        let mut f: Vec<String> = lines[i].split(' ').map(str::to_owned).collect();
        let n = f.len();
        f[n - 9] = "nan".into();
        lines[i] = f.join(" ");
    }
    // A stamp that goes back (scan 290 before 289) and one repeated (292 as 291).
    let stamp_of = |l: &str| l.split(' ').rev().nth(2).unwrap().to_owned();
    let restamp = |l: &str, t: &str| {
        let mut f: Vec<&str> = l.split(' ').collect();
        let n = f.len();
        f[n - 3] = t;
        f.join(" ")
    };
    let t288 = stamp_of(&lines[288]);
    lines[290] = restamp(&lines[290], &t288);
    let t291 = stamp_of(&lines[291]);
    lines[292] = restamp(&lines[292], &t291);
    let log = d.join("bad.clf");
    write_lines(&log, &lines);

    let out_dir = d.join("out");
    let out = run(&["replay", s(&log), "--out", s(&out_dir), "--quiet"]);
    ok(&out);
    let sm = summary(&out_dir);
    let r = &sm["input_report"];
    assert_eq!(r["bad_lines"], 50, "{sm}");
    assert_eq!(r["bad_values"], 2, "{sm}");
    assert_eq!(r["stamps_back"], 1, "{sm}");
    assert_eq!(r["stamps_repeated"], 1, "{sm}");
    assert_eq!(r["read_errors"], 0, "{sm}");
    assert_eq!(sm["scans"], 300 - 52, "{sm}");
    let err = String::from_utf8_lossy(&out.stderr);
    let closing = err.lines().last().unwrap_or("");
    assert!(
        closing.starts_with("input: 50 bad lines, 2 bad values, 1 stamps back, 1 stamps repeated"),
        "{err}"
    );

    let strict_dir = d.join("strict");
    let out = run(&[
        "replay",
        s(&log),
        "--out",
        s(&strict_dir),
        "--quiet",
        "--strict",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--strict"), "{err}");
    // The results are written all the same.
    assert_eq!(summary(&strict_dir)["input_report"]["strict"], true);
    assert_eq!(
        read(&strict_dir.join("trajectory.tum")),
        read(&out_dir.join("trajectory.tum"))
    );

    // A clean log passes --strict.
    let clean = d.join("clean.clf");
    write_lines(&clean, &sim_carmen_lines(60));
    let out = run(&[
        "replay",
        s(&clean),
        "--out",
        s(&d.join("clean")),
        "--quiet",
        "--strict",
    ]);
    ok(&out);
    assert_eq!(summary(&d.join("clean"))["input_report"]["total"], 0);
}

/// An output folder that cannot be written fails at once, before the log is read, the sensor
/// is touched or the simulator runs.
#[test]
fn unwritable_outputs_fail_before_any_work() {
    let d = tmp("in-out");
    let log = d.join("sim.clf");
    write_lines(&log, &sim_carmen_lines(300));
    // A folder under a regular file can never be made, whoever runs the test.
    let blocker = d.join("file");
    std::fs::write(&blocker, "not a folder").unwrap();
    let bad_out = blocker.join("results");
    let t0 = Instant::now();
    let out = run(&["replay", s(&log), "--out", s(&bad_out), "--quiet"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("results folder --out"), "{err}");
    assert!(err.contains("checked before starting"), "{err}");
    // No SLAM was run: no progress, no scans line.
    assert!(!err.contains("scans in"), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(20));

    // `run`: the results folder and the recording are checked before the port is opened.
    let out = run(&[
        "run",
        "--port",
        s(&d.join("no-such-port")),
        "--out",
        s(&bad_out),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("results folder --out"), "{err}");
    let out = run(&[
        "run",
        "--port",
        s(&d.join("no-such-port")),
        "--out",
        s(&d.join("live")),
        "--record",
        s(&bad_out.join("rec.mcap")),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("recording --record"), "{err}");

    // `demo`: checked before the simulation runs; `sim` and `convert` before they read.
    let t0 = Instant::now();
    let out = run(&["demo", "--scenario", "office-loops", "--out", s(&bad_out)]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("results folder --out"), "{err}");
    assert!(err.contains("checked before starting"), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    for args in [
        vec!["sim", "office-loops", s(&bad_out.join("sim.mcap"))],
        vec!["convert", s(&log), s(&bad_out.join("log.mcap"))],
    ] {
        let out = run(&args);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("the folder of output"), "{err}");
        assert!(err.contains("checked before starting"), "{err}");
    }
}

/// The format comes from the content: garbage named `.mcap` is "not an MCAP file", unknown
/// content is said to be unknown, a CARMEN log under any name replays.
#[test]
fn the_format_is_told_from_the_content() {
    let d = tmp("in-format");
    let garbage: Vec<u8> = (0..4000u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    let fake = d.join("fake.mcap");
    std::fs::write(&fake, &garbage).unwrap();
    let out = run(&["replay", s(&fake), "--out", s(&d.join("a")), "--quiet"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not an MCAP file"), "{err}");
    assert!(!err.contains("UTF-8"), "{err}");

    let unknown = d.join("fake.clf");
    std::fs::write(&unknown, &garbage).unwrap();
    let out = run(&["replay", s(&unknown), "--out", s(&d.join("b")), "--quiet"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown log format"), "{err}");

    let renamed = d.join("carmen.dat");
    write_lines(&renamed, &sim_carmen_lines(40));
    let out = run(&["replay", s(&renamed), "--out", s(&d.join("c")), "--quiet"]);
    ok(&out);
    assert_eq!(summary(&d.join("c"))["scans"], 40);
}

/// `decode` of B0h telegrams before any F4h/F7h: a warning with the count when the mode was
/// not given; `--measuring-mode 4` decodes 14 distance bits. The capture streams from a pipe.
#[cfg(unix)]
#[test]
fn decode_says_when_the_measuring_mode_is_unknown() {
    let values: Vec<u16> = (0..181).map(|i| 9000 + 10 * i as u16).collect();
    let mut cap = Vec::new();
    for _ in 0..3 {
        cap.extend(b0h(&values));
    }
    let decode = |extra: &[&str]| {
        let mut child = Command::new(BIN)
            .arg("decode")
            .arg("/dev/stdin")
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stdin = child.stdin.take().unwrap();
        let feed = cap.clone();
        let w = std::thread::spawn(move || {
            let _ = stdin.write_all(&feed);
        });
        let out = wait_bounded(child, Duration::from_secs(30));
        w.join().unwrap();
        ok(&out);
        let lines: Vec<Value> = String::from_utf8(out.stdout.clone())
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        (lines, String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (lines, err) = decode(&[]);
    let warnings: Vec<&str> = err.lines().filter(|l| l.contains("warning")).collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(warnings[0].contains("3 B0h telegrams"), "{err}");
    assert!(warnings[0].contains("--measuring-mode"), "{err}");
    let s = lines.last().unwrap();
    assert_eq!(s["values_mode_assumed"], 3);
    assert_eq!(s["bytes"], cap.len());
    let tel = &lines[0]["fields"];
    assert_eq!(tel["measuring_mode_assumed"], true);
    // 13 bits: 9000 mm is cut to 9000 − 8192 = 808 mm.
    assert_eq!(tel["min_m"], 0.808);

    let (lines, err) = decode(&["--measuring-mode", "4"]);
    assert!(!err.contains("warning"), "{err}");
    let tel = &lines[0]["fields"];
    assert_eq!(tel["measuring_mode"], 4);
    assert_eq!(tel["min_m"], 9.0);
    assert_eq!(tel["max_m"], 10.8);
}
