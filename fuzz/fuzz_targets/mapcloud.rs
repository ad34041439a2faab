//! Fuzzes the map folder's cloud reader with arbitrary bytes: no panic, and a cloud it accepts
//! is written back to the very bytes it was read from (the layout has one spelling per cloud).
#![no_main]

use fsg_io::mapfolder::{cloud_bytes, parse_cloud};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(cloud) = parse_cloud(data) {
        assert_eq!(cloud_bytes(&cloud), data);
    }
});
