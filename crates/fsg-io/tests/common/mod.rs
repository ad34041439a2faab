//! Functions shared by the integration tests of fsg-io.
#![allow(dead_code)]

use std::path::PathBuf;

#[allow(unused_imports)] // not every test binary reads the shared data
pub use fsg_testkit::shared_data;

/// A fresh temporary directory for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fsg-io-{}-{}", std::process::id(), name));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
