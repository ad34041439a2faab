//! `fsg-cli run --record` killed with SIGKILL at seeded random moments against the emulated
//! LMS 200: the recording must be a valid MCAP file as it is, missing at most the last second
//! of telegrams, and `fsg-cli recover` must turn it into a finished file with a summary.
#![cfg(unix)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{emulator, tmp, Guard, BIN};

/// What a kill may lose (s): the recording's promise.
const MAX_LOSS_S: f64 = 1.0;
/// Allowance for the time from spawning the run to its clock's start (s): the bound below
/// counts it as lost, so it can only overstate the loss.
const START_MARGIN_S: f64 = 0.25;

/// A small deterministic generator (SplitMix64) for the kill moments.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Messages of an MCAP file read linearly from its start with the mcap crate: (sequence,
/// receive time in ns from the payload), and the error that ended reading, if any.
fn read_as_is(path: &Path) -> (Vec<(u32, u64)>, Option<String>) {
    let bytes = std::fs::read(path).unwrap();
    let mut out = Vec::new();
    let stream = match mcap::MessageStream::new(&bytes) {
        Ok(s) => s,
        Err(e) => return (out, Some(e.to_string())),
    };
    for m in stream {
        match m {
            Ok(m) => {
                assert!(
                    m.data.len() > 8,
                    "telegram message {} too short",
                    m.sequence
                );
                let t = u64::from_le_bytes(m.data[..8].try_into().unwrap());
                assert_eq!(t, m.log_time, "payload stamp vs log time");
                out.push((m.sequence, t));
            }
            Err(e) => return (out, Some(e.to_string())),
        }
    }
    (out, None)
}

/// Messages the `mcap` Python package's default reader gets from `path`, `None` when the
/// package is not importable here.
fn python_count(path: &Path) -> Option<Result<u64, String>> {
    let probe = Command::new("python3")
        .args(["-c", "import mcap.reader"])
        .output()
        .ok()?;
    if !probe.status.success() {
        return None;
    }
    let o = Command::new("python3")
        .args([
            "-c",
            "import sys\nfrom mcap.reader import make_reader\n\
             with open(sys.argv[1], 'rb') as f:\n    \
             print(sum(1 for _ in make_reader(f).iter_messages()))",
        ])
        .arg(path)
        .output()
        .unwrap();
    Some(if o.status.success() {
        Ok(String::from_utf8_lossy(&o.stdout).trim().parse().unwrap())
    } else {
        Err(String::from_utf8_lossy(&o.stderr).into_owned())
    })
}

fn python_skipped_note() {
    eprintln!(
        "the mcap Python package is not importable: the standard-reader checks are skipped \
         (python/requirements-test.txt installs it)"
    );
}

/// One recording killed `delay` after the run first reported scans.
fn kill_and_check(d: &Path, name: &str, delay: Duration) {
    let link = d.join(format!("lms-{name}"));
    let rec = d.join(format!("{name}.mcap"));
    let fixed = d.join(format!("{name}-fixed.mcap"));
    let _emulator = emulator(&link);
    let spawned = Instant::now();
    let mut c = Command::new(BIN)
        .args(["run", "--port", link.to_str().unwrap(), "--baud", "500000"])
        .args(["--record", rec.to_str().unwrap(), "--out"])
        .arg(d.join(format!("{name}-out")))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let err = c.stderr.take().unwrap();
    let mut child = Guard(c);
    // The status lines end in `\r`; the first with a scan means the session is ready.
    let mut err = BufReader::new(err);
    let mut line = Vec::new();
    let limit = Duration::from_secs(20);
    loop {
        line.clear();
        let n = err.read_until(b'\r', &mut line).unwrap();
        assert!(n > 0, "run ended before its first scan");
        let s = String::from_utf8_lossy(&line);
        if s.split_once(" scans, ")
            .and_then(|(n, _)| n.trim().parse::<u64>().ok())
            .is_some_and(|n| n > 0)
        {
            break;
        }
        assert!(spawned.elapsed() < limit, "no scan within {limit:?}");
    }
    std::thread::sleep(delay);
    child.0.kill().unwrap();
    let killed = spawned.elapsed().as_secs_f64();
    let _ = child.0.wait();
    drop(err);

    // (a) The file as it is: a valid MCAP file, its telegrams in order, the last within the
    // loss bound of the kill.
    let (msgs, end_error) = read_as_is(&rec);
    assert!(!msgs.is_empty(), "{name}: no telegram recorded");
    assert!(
        msgs.iter().enumerate().all(|(i, &(s, _))| s as usize == i),
        "{name}: sequence numbers not 0, 1, 2, …"
    );
    assert!(
        msgs.windows(2).all(|w| w[0].1 < w[1].1),
        "{name}: receive times do not rise"
    );
    let last_s = msgs.last().unwrap().1 as f64 * 1e-9;
    let lost_s = killed - last_s;
    assert!(
        lost_s <= MAX_LOSS_S + START_MARGIN_S,
        "{name}: killed at ≤ {killed:.3} s, last telegram recorded at {last_s:.3} s"
    );

    // (b) recover: a finished file with a summary, read fully.
    let o = Command::new(BIN)
        .args([
            "recover",
            rec.to_str().unwrap(),
            "-o",
            fixed.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{name}: recover failed: {said}");
    assert!(
        said.contains(&format!("kept {} messages", msgs.len())) || end_error.is_some(),
        "{name}: recover said {said:?}, the file holds {} messages",
        msgs.len()
    );
    assert!(said.contains("bytes at the tail"), "{said}");
    // Only a kill inside the one write of a flush leaves a cut record at the end.
    if end_error.is_none() {
        assert!(said.contains("dropped 0 bytes"), "{name}: {said}");
    }
    let (fixed_msgs, fixed_error) = read_as_is(&fixed);
    assert_eq!(fixed_error, None, "{name}: recovered file");
    assert!(fixed_msgs.len() >= msgs.len());
    assert_eq!(
        fixed_msgs[..msgs.len()],
        msgs[..],
        "{name}: recovered telegrams"
    );
    let bytes = std::fs::read(&fixed).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("the recovered file has a summary");
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.message_count, fixed_msgs.len() as u64);
    assert!(!summary.chunk_indexes.is_empty());
    let topics = fsg_io::mcap::list_topics(&fixed).unwrap();
    assert_eq!(topics.len(), 1, "{topics:?}");
    assert_eq!(topics[0].topic, "/lms200/telegrams");
    assert_eq!(topics[0].messages, Some(fixed_msgs.len() as u64));

    // The replay reads the killed recording as it is.
    let r = Command::new(BIN)
        .args(["replay", rec.to_str().unwrap(), "--quiet", "--out"])
        .arg(d.join(format!("{name}-replay")))
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "{name}: replay of the killed recording: {}",
        String::from_utf8_lossy(&r.stderr)
    );

    match python_count(&rec) {
        None => python_skipped_note(),
        Some(as_is) => {
            if end_error.is_none() {
                assert_eq!(
                    as_is,
                    Ok(msgs.len() as u64),
                    "{name}: Python, file as it is"
                );
            }
            let fixed_count = python_count(&fixed).unwrap();
            assert_eq!(
                fixed_count,
                Ok(fixed_msgs.len() as u64),
                "{name}: Python, recovered file"
            );
        }
    }
}

#[test]
fn a_recording_killed_at_random_moments_is_readable_and_recoverable() {
    let d = tmp("crash");
    for seed in [1u64, 2, 3] {
        let mut s = seed;
        // 0.2 … 2.7 s after the first scan: before, at and after the first chunks.
        let delay = Duration::from_millis(200 + splitmix(&mut s) % 2500);
        kill_and_check(&d, &format!("seed{seed}"), delay);
    }
}

#[test]
fn recover_refuses_garbage_and_files_it_cannot_read() {
    let d = tmp("recover-garbage");
    let garbage = d.join("garbage.mcap");
    std::fs::write(&garbage, b"this is not an MCAP file").unwrap();
    for (input, expect) in [
        (garbage.clone(), "not an MCAP file"),
        (d.join("missing.mcap"), "missing.mcap"),
    ] {
        let o = Command::new(BIN)
            .args(["recover", input.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(err.contains(expect), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
