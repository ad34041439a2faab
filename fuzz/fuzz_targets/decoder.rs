//! Fuzzes the streaming decoder and the reply/command parsers. Invariants, not just no-panic:
//! memory stays bounded, every emitted telegram has a valid CRC, and the chunking chosen by the
//! first input byte gives the same telegrams as one feed.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lms200::command::Command;
use lms200::config::MeasuringMode;
use lms200::reply::Reply;
use lms200::{crc16, Decoder, DecoderConfig, Direction, Event};

fn collect(dec: &mut Decoder, data: &[u8], chunk: usize) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for c in data.chunks(chunk.max(1)) {
        dec.feed(c, |e| {
            if let Event::Telegram(t) = e {
                let b = t.as_bytes();
                let n = b.len();
                assert_eq!(crc16(&b[..n - 2]), u16::from_le_bytes([b[n - 2], b[n - 1]]));
                match t.direction() {
                    Direction::Reply => {
                        if let Ok(r) = Reply::parse(&t) {
                            if let Reply::Values(m) = r.reply {
                                for code in [0u8, 1, 2, 3, 4, 5, 6, 0x0F, 0x3F] {
                                    let mode = MeasuringMode::from_code(code).unwrap();
                                    for v in m.values(mode) {
                                        let _ = v.metres(m.units);
                                    }
                                }
                            }
                            let _ = r.reply.error_entries().count();
                        }
                    }
                    Direction::Request => {
                        if let Ok(c) = Command::parse(&t) {
                            // Re-encoding a parsed command reproduces the telegram.
                            assert_eq!(c.encode(t.address()).as_bytes(), b);
                        }
                    }
                }
                out.push(b.to_vec());
            }
        });
        assert!(dec.buffered() <= Decoder::CAPACITY);
    }
    while dec.abort_partial() {
        while dec.poll().is_some() {}
    }
    out
}

fuzz_target!(|data: &[u8]| {
    let Some((&first, rest)) = data.split_first() else {
        return;
    };
    for direction in [Direction::Reply, Direction::Request] {
        let cfg = DecoderConfig {
            direction,
            lms_address: None,
        };
        let whole = collect(&mut Decoder::new(cfg), rest, rest.len());
        let parted = collect(&mut Decoder::new(cfg), rest, first as usize % 64 + 1);
        assert_eq!(whole, parted);
    }
});
