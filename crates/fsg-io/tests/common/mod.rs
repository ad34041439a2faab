//! Functions shared by the integration tests of fsg-io.
#![allow(dead_code)]

use std::path::PathBuf;

/// `shared/data/<rel>` beside the repository (or under `$FSG_SHARED/data`), or `None` after
/// printing a SKIPPED line.
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let base = std::env::var_os("FSG_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let p = base.join("data").join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!(
            "SKIPPED: {} not found (the shared reference data is absent)",
            p.display()
        );
        None
    }
}

/// A fresh temporary directory for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fsg-io-{}-{}", std::process::id(), name));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
