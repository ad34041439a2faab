//! Shared helpers of the workspace integration tests.

#![deny(missing_docs)]

use std::path::PathBuf;

/// The repository root (the parent of this `tests/` package).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// `../shared/data/<rel>` beside the repository (or under `$FSG_SHARED/data`), when it exists.
/// Tests that need real data call this and skip, with a message saying so, on `None`.
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let base = std::env::var_os("FSG_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("..").join("shared"));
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
