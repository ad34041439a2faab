//! Fuzzes the segment map loader with arbitrary bytes: no panic, and a map it accepts is written
//! and read back unchanged.
#![no_main]

use fsg_io::segmap::{read_segment_map, write_segment_map};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(map) = read_segment_map(data) {
        let mut text = Vec::new();
        write_segment_map(&mut text, &map).expect("writing to memory");
        let again = read_segment_map(text.as_slice()).expect("a written map reads back");
        assert_eq!(map, again);
    }
});
