//! Helpers shared by the end-to-end tests of the `fsg-cli` binary: scratch folders, bounded
//! runs, an emulated LMS 200, simulator logs in CARMEN form and B0h telegrams.

// Each test binary uses a part of these.
#![allow(dead_code)]

use std::fmt::Write as _;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use fsg_core::Pose2;
use serde_json::Value;

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_fsg-cli");

/// An empty scratch folder `fsg-cli-NAME` under cargo's test temporary folder.
pub fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("fsg-cli-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A path as an argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A text file's content; the path in the panic message.
pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The summary.json of a results folder.
pub fn summary(dir: &Path) -> Value {
    serde_json::from_str(&read(&dir.join("summary.json"))).unwrap()
}

/// Waits for `child` within `limit`: a hanging run fails the test instead of blocking it.
pub fn wait_bounded(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "fsg-cli did not finish within {limit:?}; stderr:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Runs the binary with `args` (no stdin) to completion within `limit`.
pub fn run_bounded(args: &[&str], limit: Duration) -> Output {
    let child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_bounded(child, limit)
}

/// Kills the child even when an assertion fails.
pub struct Guard(pub Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// An emulated LMS (clean line, quick power-on) reachable at `link`; returns once it is up.
pub fn emulator(link: &Path) -> Guard {
    let mut c = Command::new(BIN)
        .args(["emulate", "--power-on-delay-ms", "100", "--link"])
        .arg(link)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(c.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with("/dev/"), "emulator printed {line:?}");
    assert!(link.exists());
    Guard(c)
}

/// One old-style CARMEN `FLASER` line (no newline) of a simulator frame: the LMS words in mm
/// as ranges in m, error codes as the cm-mode code 81.83 m that classic logs carry, the
/// odometry `o` (m, m, rad) as both pose fields, stamp `t` (s) and a logger stamp 1000 s
/// earlier.
pub fn flaser_line(words: &[u16], o: &Pose2, t: f64) -> String {
    let mut line = format!("FLASER {}", words.len());
    for &w in words {
        let v = w & 0x1FFF;
        if v >= 0x1FF7 {
            line.push_str(" 81.83");
        } else {
            let _ = write!(line, " {:.3}", f64::from(v) * 1e-3);
        }
    }
    let _ = write!(
        line,
        " {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {t:.6} nohost {:.6}",
        o.x,
        o.y,
        o.phi,
        o.x,
        o.y,
        o.phi,
        t - 1000.0
    );
    line
}

/// A B0h telegram of `values` (mm units, no partial scan).
pub fn b0h(values: &[u16]) -> Vec<u8> {
    let mut data = Vec::new();
    let info = values.len() as u16 | (1 << 14);
    data.extend_from_slice(&info.to_le_bytes());
    for v in values {
        data.extend_from_slice(&v.to_le_bytes());
    }
    lms200::Encoded::new(0x80, 0xB0, &data, Some(0x10))
        .unwrap()
        .as_bytes()
        .to_vec()
}
