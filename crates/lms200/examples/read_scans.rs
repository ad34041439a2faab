//! Reads scans from an LMS 200 (or `fsg-cli emulate`) and prints one line per scan.
//!
//! ```text
//! cargo run -p lms200 --example read_scans -- /dev/ttyUSB0 [BAUD] [COUNT]
//! ```

use lms200::driver::{Driver, DriverConfig, DriverEvent};
use lms200::session::SessionEvent;
use lms200::Baud;
use std::time::Duration;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().ok_or("usage: read_scans PORT [BAUD] [COUNT]")?;
    let baud: u32 = args.next().map_or(Ok(38400), |s| s.parse())?;
    let count: usize = args.next().map_or(Ok(10), |s| s.parse())?;
    let mut cfg = DriverConfig::new(path);
    cfg.session.target_baud =
        Baud::from_bits_per_second(baud).ok_or("baud: 9600, 19200, 38400 or 500000")?;
    let mut d = Driver::open(cfg)?;
    let mut n = 0;
    while n < count {
        match d.poll(Duration::from_millis(100))? {
            Some(DriverEvent::Session(SessionEvent::Measurement(m))) => {
                n += 1;
                let valid: Vec<f64> = m
                    .words()
                    .iter()
                    .filter_map(|w| lms200::Value::decode(*w, m.mode).metres(m.units).ok())
                    .collect();
                let min = valid.iter().cloned().fold(f64::INFINITY, f64::min);
                println!(
                    "t={:.3}s values={} valid={} min={:.3}m",
                    m.received_at.as_secs_f64(),
                    m.len,
                    valid.len(),
                    min
                );
            }
            Some(e) => eprintln!("{e:?}"),
            None => {}
        }
    }
    let s = d.session().decoder_stats();
    eprintln!(
        "telegrams={} crc_errors={} skipped={}",
        s.telegrams, s.crc_errors, s.skipped_bytes
    );
    Ok(())
}
