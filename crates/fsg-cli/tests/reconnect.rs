//! `fsg-cli run` across an unplugged scanner: the emulator's pseudo-terminal is closed mid-run
//! and its path (a symbolic link, as a udev rule would give) vanishes; a new emulator appears at
//! the same path. The run must report the loss, reopen the port, set the LMS up again and go on
//! with the same pipeline, results folder and recording.

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;
use common::{emulator, tmp, Guard, BIN};

/// "Unplugs" the emulator: its process (and pty) ends at once and the path vanishes.
fn unplug(mut e: Guard, link: &Path) {
    let _ = e.0.kill();
    let _ = e.0.wait();
    let _ = std::fs::remove_file(link);
}

/// A live run with its standard error collected as it comes (status lines end in `\r`).
struct LiveRun {
    child: Guard,
    err: Arc<Mutex<String>>,
}

impl LiveRun {
    /// `fsg-cli run` on the emulator behind `link` at 500 kBd, results in `out`, with `extra`
    /// options.
    fn on(link: &Path, out: &Path, extra: &[&str]) -> Self {
        let mut args = vec!["run", "--port", link.to_str().unwrap(), "--baud", "500000"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        LiveRun::start(&args)
    }

    fn start(args: &[&str]) -> Self {
        let mut c = Command::new(BIN)
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let err = Arc::new(Mutex::new(String::new()));
        let (mut pipe, sink) = (c.stderr.take().unwrap(), err.clone());
        std::thread::spawn(move || {
            let mut b = [0u8; 4096];
            while let Ok(n) = pipe.read(&mut b) {
                if n == 0 {
                    break;
                }
                sink.lock()
                    .unwrap()
                    .push_str(&String::from_utf8_lossy(&b[..n]));
            }
        });
        LiveRun {
            child: Guard(c),
            err,
        }
    }

    fn stderr(&self) -> String {
        self.err.lock().unwrap().clone()
    }

    /// Waits until `pred` holds on the standard error so far.
    fn wait_for(&self, what: &str, limit: Duration, pred: impl Fn(&str) -> bool) {
        let start = Instant::now();
        while !pred(&self.stderr()) {
            assert!(
                start.elapsed() < limit,
                "no {what} within {limit:?}; stderr:\n{}",
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits for the exit; returns success.
    fn finish(mut self, limit: Duration) -> (bool, String) {
        let start = Instant::now();
        loop {
            if let Some(s) = self.child.0.try_wait().unwrap() {
                // Let the reader thread take the last bytes.
                std::thread::sleep(Duration::from_millis(50));
                return (s.success(), self.stderr());
            }
            assert!(
                start.elapsed() < limit,
                "run did not end within {limit:?}; stderr:\n{}",
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Scans fed so far, from the last status line (`\r123 scans, ...`).
fn scans_so_far(err: &str) -> u64 {
    err.rsplit('\r')
        .find_map(|s| s.split_once(" scans, ").and_then(|(n, _)| n.parse().ok()))
        .unwrap_or(0)
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The stamps (s) of a TUM trajectory.
fn stamps(p: &Path) -> Vec<f64> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(|l| l.split_whitespace().next().unwrap().parse().unwrap())
        .collect()
}

/// Replays the recording `rec` into `replayed`: its trajectory and map are the live run's in
/// `out`, byte for byte.
fn assert_replay_is_live(rec: &Path, out: &Path, replayed: &Path) {
    let r = Command::new(BIN)
        .args(["replay", rec.to_str().unwrap(), "--out"])
        .arg(replayed)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "replay: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    for f in ["trajectory.tum", "map.json"] {
        assert!(
            std::fs::read(out.join(f)).unwrap() == std::fs::read(replayed.join(f)).unwrap(),
            "replayed {f} differs from the live one"
        );
    }
}

/// The tests run one at a time: each drives real processes on pseudo-terminals against the
/// clock (pacing, silence timeouts), and four at once on a loaded 2-core machine can starve one.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: Mutex<()> = Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

#[test]
fn run_survives_an_unplug_and_continues_on_the_replugged_scanner() {
    let _serial = serial();
    let d = tmp("reconnect");
    let link = d.join("lms");
    let (rec, out, replayed) = (d.join("r.mcap"), d.join("live"), d.join("replay"));
    let e1 = emulator(&link);
    let run = LiveRun::on(
        &link,
        &out,
        &[
            "--max-scans",
            "150",
            "--reconnect-timeout",
            "30",
            "--record",
            rec.to_str().unwrap(),
        ],
    );
    let limit = Duration::from_secs(30);
    run.wait_for("40 scans", limit, |e| scans_so_far(e) >= 40);
    unplug(e1, &link);
    run.wait_for("loss report", limit, |e| e.contains("scanner lost"));
    // The path is gone: at least the first reopening attempt fails.
    run.wait_for("failed reopening", limit, |e| e.contains("next attempt in"));
    let e2 = emulator(&link);
    run.wait_for("reconnection", limit, |e| e.contains("scanner back after"));
    let (ok, err) = run.finish(limit);
    drop(e2);
    assert!(ok, "run failed: {err}");

    let s = summary(&out);
    let live = &s["live"];
    assert_eq!(live["end"], "max-scans", "{live}");
    assert_eq!(live["scans_fed"], 150, "{live}");
    assert_eq!(live["reconnects"], 1, "{live}");
    assert!(live["partial_telegrams_dropped"].as_u64().unwrap() <= 1);
    let outages = live["outages"].as_array().unwrap();
    assert_eq!(outages.len(), 1, "{live}");
    let o = &outages[0];
    let lost = o["lost_at_s"].as_f64().unwrap();
    let reopened = o["reopened_at_s"].as_f64().unwrap();
    let ready = o["ready_at_s"].as_f64().unwrap();
    assert!(o["reopen_attempts"].as_u64().unwrap() >= 2, "{o}");
    assert!(lost < reopened && reopened < ready, "{o}");

    // Every fed scan is in the trajectory once, in receive order: the stamps rise strictly,
    // and split at the outage into the two sessions, both substantial.
    let t = stamps(&out.join("trajectory.tum"));
    assert_eq!(t.len(), 150);
    assert_eq!(s["scans"], 150);
    assert!(
        t.windows(2).all(|w| w[0] < w[1]),
        "a stamp repeats or falls"
    );
    let before = t.iter().filter(|&&x| x <= lost).count();
    let after = t.iter().filter(|&&x| x >= reopened).count();
    assert_eq!(before + after, 150, "a scan between loss and reopening");
    assert!(before >= 40 && after >= 40, "{before} + {after} scans");
    // At 500 kBd every scan period (26.64 ms) brings a scan: only the outage leaves a gap.
    let gaps = t.windows(2).filter(|w| w[1] - w[0] > 0.5).count();
    assert_eq!(gaps, 1, "gaps in the stamps");

    // The recording went on across the reconnection: its replay is the live run.
    assert_replay_is_live(&rec, &out, &replayed);
}

#[test]
fn a_scanner_lost_for_good_ends_the_run_with_its_results() {
    let _serial = serial();
    let d = tmp("reconnect-timeout");
    let link = d.join("lms");
    let out = d.join("live");
    let e = emulator(&link);
    let run = LiveRun::on(&link, &out, &["--reconnect-timeout", "1.5"]);
    let limit = Duration::from_secs(30);
    run.wait_for("20 scans", limit, |e| scans_so_far(e) >= 20);
    unplug(e, &link);
    let (ok, err) = run.finish(limit);
    assert!(
        !ok,
        "the run should fail once the reconnect timeout is over"
    );
    assert!(err.contains("not back within"), "{err}");
    let s = summary(&out);
    let live = &s["live"];
    assert_eq!(live["end"], "error");
    assert_eq!(live["reconnects"], 0);
    let o = &live["outages"][0];
    assert!(o["ready_at_s"].is_null() && o["reopen_attempts"].as_u64().unwrap() >= 1);
    // What came before the loss is processed and written.
    let n = live["scans_fed"].as_u64().unwrap();
    assert!(n >= 20, "{live}");
    assert_eq!(stamps(&out.join("trajectory.tum")).len() as u64, n);
}

#[test]
fn ctrl_c_while_the_scanner_is_lost_writes_the_results() {
    let _serial = serial();
    let d = tmp("reconnect-ctrlc");
    let link = d.join("lms");
    let out = d.join("live");
    let e = emulator(&link);
    let run = LiveRun::on(&link, &out, &[]);
    let limit = Duration::from_secs(30);
    run.wait_for("20 scans", limit, |e| scans_so_far(e) >= 20);
    unplug(e, &link);
    run.wait_for("loss report", limit, |e| e.contains("scanner lost"));
    let pid = run.child.0.id().to_string();
    assert!(Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    let (ok, err) = run.finish(limit);
    assert!(ok, "{err}");
    let live = &summary(&out)["live"];
    assert_eq!(live["end"], "ctrl-c", "{live}");
    assert_eq!(live["outages"].as_array().unwrap().len(), 1);
    assert!(live["scans_fed"].as_u64().unwrap() >= 20);
}

/// A rectangular room seen from inside (x ∈ [−2, 3] m, y up to 4 m), in mm, beams over 0…180°.
fn room(words: &mut [u16]) {
    let n = words.len();
    for (i, w) in words.iter_mut().enumerate() {
        let th = std::f64::consts::PI * i as f64 / (n - 1) as f64;
        let (c, s) = (th.cos(), th.sin());
        let mut r = f64::INFINITY;
        if c > 1e-9 {
            r = r.min(3.0 / c);
        }
        if c < -1e-9 {
            r = r.min(-2.0 / c);
        }
        if s > 1e-9 {
            r = r.min(4.0 / s);
        }
        *w = (r * 1000.0).min(8000.0) as u16;
    }
}

#[test]
fn run_survives_a_cable_unplug_while_the_lms_streams_on() {
    let _serial = serial();
    use lms200::driver::PtyEmulator;
    use lms200::emulator::{EmulatorConfig, FnSource};
    let d = tmp("reconnect-cable");
    let link = d.join("lms");
    let (rec, out, replayed) = (d.join("r.mcap"), d.join("live"), d.join("replay"));
    let mut emu = PtyEmulator::spawn(
        EmulatorConfig {
            power_on_delay: Duration::from_millis(100),
            ..EmulatorConfig::default()
        },
        FnSource(room),
    )
    .unwrap();
    std::os::unix::fs::symlink(emu.path(), &link).unwrap();
    let run = LiveRun::on(
        &link,
        &out,
        &[
            "--max-scans",
            "150",
            "--reconnect-timeout",
            "30",
            "--record",
            rec.to_str().unwrap(),
        ],
    );
    let limit = Duration::from_secs(30);
    run.wait_for("40 scans", limit, |e| scans_so_far(e) >= 40);
    let writes = emu.stats().config_writes;
    // The cable comes out; the LMS keeps its 500 kBd and streams on.
    emu.unplug();
    std::fs::remove_file(&link).unwrap();
    run.wait_for("loss report", limit, |e| e.contains("scanner lost"));
    run.wait_for("failed reopening", limit, |e| e.contains("next attempt in"));
    let path = emu.replug().unwrap().to_owned();
    std::os::unix::fs::symlink(&path, &link).unwrap();
    run.wait_for("reconnection", limit, |e| e.contains("scanner back after"));
    let (ok, err) = run.finish(limit);
    assert!(ok, "run failed: {err}");
    // The device was found at its running rate and already configured: no EEPROM write.
    assert_eq!(emu.stats().config_writes, writes);
    emu.stop();

    let s = summary(&out);
    let live = &s["live"];
    assert_eq!(live["end"], "max-scans", "{live}");
    assert_eq!(live["reconnects"], 1, "{live}");
    let o = &live["outages"][0];
    let (lost, reopened) = (
        o["lost_at_s"].as_f64().unwrap(),
        o["reopened_at_s"].as_f64().unwrap(),
    );
    assert!(o["ready_at_s"].as_f64().unwrap() > reopened, "{o}");
    let t = stamps(&out.join("trajectory.tum"));
    assert_eq!(t.len(), 150);
    assert!(
        t.windows(2).all(|w| w[0] < w[1]),
        "a stamp repeats or falls"
    );
    let before = t.iter().filter(|&&x| x <= lost).count();
    let after = t.iter().filter(|&&x| x >= reopened).count();
    assert_eq!(before + after, 150);
    assert!(before >= 40 && after >= 40, "{before} + {after} scans");
    assert_replay_is_live(&rec, &out, &replayed);
}
