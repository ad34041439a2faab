//! Fuzzes the MCAP log reader (ROS 2 LaserScan/Odometry/TF and raw LMS 200 telegram channels)
//! with arbitrary files: opening, listing the topics and reading every record must return
//! errors, never panic, and must end.
#![no_main]

use std::io::Write;

use fsg_io::mcap::{list_topics_in, McapOptions, McapReader};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The reader works on files (it seeks to the summary); one scratch file per process.
    let path = std::env::temp_dir().join(format!("fsg-fuzz-mcap-{}.mcap", std::process::id()));
    let mut f = std::fs::File::create(&path).expect("scratch file");
    f.write_all(data).expect("scratch file");
    drop(f);
    let mut file = std::fs::File::open(&path).expect("scratch file");
    let _ = list_topics_in(&mut file, &path);
    let file = std::fs::File::open(&path).expect("scratch file");
    if let Ok(reader) = McapReader::from_file(&path, file, McapOptions::default()) {
        for r in reader.take(1_000_000) {
            let _ = r;
        }
    }
});
