//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The shared data file `rel` (under `shared/data/`), or `None` after printing a SKIPPED line.
/// Located via `FSG_SHARED` or `CARGO_MANIFEST_DIR/../../../shared`.
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let root = std::env::var_os("FSG_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let p = root.join("data").join(rel);
    if p.exists() {
        Some(p)
    } else {
        println!("SKIPPED: shared data {} not found", p.display());
        None
    }
}

/// Parses space-separated hex bytes.
pub fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|t| u8::from_str_radix(t, 16).expect("hex byte"))
        .collect()
}

/// Repeats `word` (little-endian) `n` times.
pub fn words(word: u16, n: usize) -> Vec<u8> {
    (0..n).flat_map(|_| word.to_le_bytes()).collect()
}
