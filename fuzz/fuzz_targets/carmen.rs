//! Fuzzes the CARMEN log reader with arbitrary bytes: it must never panic, must end, and must
//! account for what it read (records yielded, refused and skipped never exceed the lines), the same
//! way whether the bytes come in one buffer or through a one-byte-at-a-time reader.
#![no_main]

use std::io::{BufReader, Cursor};

use fsg_io::carmen::{CarmenConfig, CarmenReader};
use libfuzzer_sys::fuzz_target;

fn records<R: std::io::BufRead>(input: R) -> Option<(Vec<String>, u64)> {
    let mut reader = CarmenReader::new(input, CarmenConfig::default()).ok()?;
    let mut out = Vec::new();
    for r in reader.by_ref() {
        out.push(format!("{r:?}"));
    }
    let s = reader.summary();
    let skipped: u64 = s.skipped.values().sum();
    assert!(s.scans + s.odometry + s.errors + skipped <= reader.line(), "{s:?}");
    Some((out, reader.line()))
}

fuzz_target!(|data: &[u8]| {
    let whole = records(Cursor::new(data.to_vec()));
    let trickled = records(BufReader::with_capacity(1, Cursor::new(data.to_vec())));
    assert_eq!(whole, trickled);
});
