//! The memory of a replay does not grow with the length of the run: the per-scan records go to
//! disk as they are produced, and only the estimator's state stays in memory. A simulator run
//! played forwards and backwards (the robot driving its path to and fro) makes a long log of a
//! bounded world, so that the estimator's own state stays bounded too.

#![cfg(target_os = "linux")]

use std::io::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{flaser_line, s, summary, tmp, wait_bounded, BIN};

/// Peak RSS of a long run at most this many times that of a run a tenth as long.
const GROWTH_BOUND: f64 = 1.2;

/// Writes a CARMEN log of `scans` scans: the simulator's frames of `scenario` forwards, then
/// backwards, and so on, with stamps that keep going (s) and the odometry as read at each frame.
fn write_to_and_fro_log(path: &Path, scenario: &str, scans: usize) {
    let sc = fsg_sim::Scenario::preset(scenario).unwrap();
    let mut sim = fsg_sim::Simulator::try_new(sc, 3).unwrap();
    let period = sim.scenario().sensor.variant.scan_period_s();
    let mut frame = fsg_sim::Frame::with_capacity(361);
    let mut frames = Vec::new();
    while sim.next_frame(&mut frame) {
        frames.push((frame.words.clone(), frame.odometry));
    }
    assert!(frames.len() > 100, "{} frames", frames.len());
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    writeln!(out, "# simulated CARMEN log, driven to and fro").unwrap();
    let n = frames.len();
    for k in 0..scans {
        // 0 … n−1, n−2 … 0, 1 … : the frames of a path driven back and forth.
        let lap = k / (n - 1);
        let at = k % (n - 1);
        let i = if lap % 2 == 0 { at } else { n - 1 - at };
        let (words, odometry) = &frames[i];
        let t = 1000.0 + k as f64 * period;
        writeln!(out, "{}", flaser_line(words, odometry, t)).unwrap();
    }
    out.flush().unwrap();
}

/// Peak RSS of the process `pid` so far (bytes), `None` once it is gone.
fn peak_rss(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb = status.lines().find_map(|l| l.strip_prefix("VmHWM:"))?;
    Some(
        kb.trim()
            .trim_end_matches("kB")
            .trim()
            .parse::<u64>()
            .ok()?
            * 1024,
    )
}

/// The largest peak RSS of the children waited for so far (bytes).
fn children_peak_rss() -> u64 {
    // SAFETY: getrusage only writes the struct it is given, which lives on this frame.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) };
    assert_eq!(rc, 0, "getrusage failed");
    u64::try_from(u.ru_maxrss).unwrap() * 1024
}

/// What a replay took: its scans, and its peak RSS while it mapped (before it wrote the
/// results folder, whose first file is the trajectory) and over the whole run (bytes).
struct Peaks {
    scans: u64,
    mapping: u64,
    whole: u64,
}

/// Replays `log` into `out` with the paper's system (one EKF map: the estimator's state is
/// bounded by the world, not by the run).
fn replay(log: &Path, out: &Path) -> Peaks {
    let child = Command::new(BIN)
        .args([
            "replay",
            s(log),
            "--out",
            s(out),
            "--quiet",
            "--mode",
            "paper",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let first_output = out.join("trajectory.tum");
    let mut mapping = 0;
    while !first_output.exists() {
        match peak_rss(pid) {
            Some(p) => mapping = p,
            None => break,
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let done = wait_bounded(child, Duration::from_secs(900));
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    Peaks {
        scans: summary(out)["scans"].as_u64().unwrap(),
        mapping,
        whole: children_peak_rss(),
    }
}

#[test]
fn peak_memory_of_a_long_replay_stays_flat() {
    let dir = tmp("memory");
    let (short, long) = (2_500, 25_000);
    let short_log = dir.join("short.clf");
    let long_log = dir.join("long.clf");
    write_to_and_fro_log(&short_log, "corridor-people", short);
    write_to_and_fro_log(&long_log, "corridor-people", long);
    // The short run first: the children's peak is then its own, and after the long run the
    // larger of the two.
    let a = replay(&short_log, &dir.join("short"));
    let b = replay(&long_log, &dir.join("long"));
    assert_eq!((a.scans, b.scans), (short as u64, long as u64));
    let mb = |b: u64| b as f64 / 1e6;
    eprintln!(
        "peak RSS while mapping: {short} scans {:.1} MB, {long} scans {:.1} MB; whole run \
         (with the results folder): {:.1} MB, {:.1} MB",
        mb(a.mapping),
        mb(b.mapping),
        mb(a.whole),
        mb(b.whole)
    );
    assert!(a.mapping > 0 && b.mapping > 0);
    let ratio = b.mapping as f64 / a.mapping as f64;
    assert!(
        ratio <= GROWTH_BOUND,
        "peak RSS while mapping grew {ratio:.3}x"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
