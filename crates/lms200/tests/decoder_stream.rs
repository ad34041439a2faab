//! The streaming decoder against the stream-situation matrix (empty, byte by byte, in one go,
//! bad CRC then good, garbage before, frames split across feeds, false headers, ACK/NAK, bounded
//! memory) and a proptest that any chunking yields the same telegrams.

use lms200::decoder::{Decoder, DecoderConfig, Event};
use lms200::{Direction, Encoded};
use proptest::prelude::*;

/// What we compare across chunkings: telegrams (bytes), ACK/NAK, CRC errors, in order.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Seen {
    T(Vec<u8>),
    Ack,
    Nak,
    Crc,
}

fn run(dec: &mut Decoder, chunks: &[&[u8]]) -> (Vec<Seen>, u64) {
    let mut out = Vec::new();
    let mut skipped = 0;
    for c in chunks {
        dec.feed(c, |e| match e {
            Event::Telegram(t) => out.push(Seen::T(t.as_bytes().to_vec())),
            Event::Ack => out.push(Seen::Ack),
            Event::Nak => out.push(Seen::Nak),
            Event::CrcError { .. } => out.push(Seen::Crc),
            Event::Skipped(n) => skipped += n as u64,
        });
        assert!(dec.buffered() <= Decoder::CAPACITY);
    }
    (out, skipped)
}

fn a0() -> Vec<u8> {
    Encoded::new(0x80, 0xA0, &[0], Some(0x10))
        .unwrap()
        .as_bytes()
        .to_vec()
}

fn b0(n: usize, word: u16) -> Vec<u8> {
    let mut d = (0x4000u16 | n as u16).to_le_bytes().to_vec();
    for _ in 0..n {
        d.extend_from_slice(&word.to_le_bytes());
    }
    Encoded::new(0x80, 0xB0, &d, Some(0x10))
        .unwrap()
        .as_bytes()
        .to_vec()
}

#[test]
fn empty_input_gives_nothing() {
    let mut d = Decoder::default();
    assert_eq!(run(&mut d, &[&[]]), (vec![], 0));
    assert!(d.poll().is_none());
}

#[test]
fn byte_by_byte_emits_only_at_the_last_byte() {
    let t = b0(361, 0x0280); // values containing 02 and 80 bytes: false STX/ADDR pairs
    let mut d = Decoder::default();
    for (i, b) in t.iter().enumerate() {
        let (seen, _) = run(&mut d, &[std::slice::from_ref(b)]);
        if i + 1 < t.len() {
            assert!(seen.is_empty(), "event before the last byte at {i}");
        } else {
            assert_eq!(seen, vec![Seen::T(t.clone())]);
        }
    }
    assert_eq!(d.buffered(), 0);
}

#[test]
fn two_in_one_go_and_garbage_before() {
    let mut s = vec![0xFF, 0x00, 0x80, 0x06];
    s.extend(a0());
    s.push(0x15);
    s.extend(b0(181, 500));
    let mut d = Decoder::default();
    let (seen, skipped) = run(&mut d, &[&s]);
    assert_eq!(
        seen,
        vec![Seen::Ack, Seen::T(a0()), Seen::Nak, Seen::T(b0(181, 500))]
    );
    assert_eq!(skipped, 3);
    assert_eq!(d.stats().telegrams, 2);
    assert_eq!(d.stats().skipped_bytes, 3);
}

#[test]
fn bad_crc_then_good_frames() {
    let mut bad = b0(181, 500);
    let k = bad.len() - 1;
    bad[k] ^= 0x01;
    let mut s = bad.clone();
    s.extend(a0());
    s.extend(a0());
    let mut d = Decoder::default();
    let (seen, skipped) = run(&mut d, &[&s]);
    assert_eq!(seen, vec![Seen::Crc, Seen::T(a0()), Seen::T(a0())]);
    assert_eq!(skipped, bad.len() as u64);
    assert_eq!(d.stats().crc_errors, 1);
}

#[test]
fn truncated_frame_followed_by_a_real_one_inside_its_length() {
    // The device cuts a B0h after 11 bytes and sends ACK + A0h + a fresh B0h (§9.4).
    let full = b0(361, 0x1234);
    let mut s = full[..11].to_vec();
    s.push(0x06);
    s.extend(a0());
    s.extend(&full);
    let mut d = Decoder::default();
    let (seen, skipped) = run(&mut d, &[&s]);
    assert_eq!(
        seen,
        vec![Seen::Crc, Seen::Ack, Seen::T(a0()), Seen::T(full)]
    );
    assert_eq!(skipped, 11);
}

#[test]
fn split_across_feeds_is_completed() {
    let t = b0(401, 7);
    let mut d = Decoder::default();
    let (seen, _) = run(&mut d, &[&t[..3], &t[3..400], &t[400..]]);
    assert_eq!(seen, vec![Seen::T(t)]);
}

#[test]
fn false_headers_are_rejected_early() {
    // The real false header of the capture, then a good A0h: no waiting for 8 bytes of LEN.
    let mut s = vec![0x02, 0x80, 0x02, 0x00, 0x02, 0x42, 0x00, 0x40];
    s.extend(a0());
    let mut d = Decoder::default();
    let (seen, skipped) = run(&mut d, &[&s]);
    assert_eq!(seen, vec![Seen::T(a0())]);
    assert_eq!(skipped, 8);
    // An impossible length for the code: A0h with LEN 444 is rejected at once.
    let mut d = Decoder::default();
    let (seen, _) = run(&mut d, &[&[0x02, 0x80, 0xBC, 0x01, 0xA0]]);
    assert!(seen.is_empty());
    assert_eq!(d.buffered(), 0);
    assert_eq!(d.stats().rejected_headers, 1);
    // B0h whose INFO count disagrees with LEN.
    let mut d = Decoder::default();
    let (seen, _) = run(&mut d, &[&[0x02, 0x80, 0xD6, 0x02, 0xB0, 0x67, 0x41]]);
    assert!(seen.is_empty());
    assert!(!d.has_partial());
    // Wrong LMS address when one is expected.
    let mut d = Decoder::new(DecoderConfig {
        direction: Direction::Reply,
        lms_address: Some(1),
    });
    let (seen, _) = run(&mut d, &[&a0()]);
    assert!(seen.is_empty());
}

#[test]
fn inter_byte_timeout_rescans_the_partial_frame() {
    // A plausible header that never completes, with a complete A0h inside its declared length.
    let mut s = vec![0x02, 0x80, 0xD6, 0x02, 0xB0, 0x69, 0x41, 0x00];
    s.extend(a0());
    let mut d = Decoder::default();
    let (seen, _) = run(&mut d, &[&s]);
    assert!(seen.is_empty());
    assert!(d.has_partial());
    assert!(d.abort_partial());
    let (seen, skipped) = run(&mut d, &[&[]]);
    assert_eq!(seen, vec![Seen::T(a0())]);
    assert_eq!(skipped, 8);
    assert_eq!(d.stats().timeouts, 1);
}

#[test]
fn requests_are_decoded_for_the_emulator() {
    let mut d = Decoder::for_requests();
    let c = lms200::Command::Status.encode(0);
    let mut s = vec![0x06];
    s.extend_from_slice(c.as_bytes());
    let (seen, skipped) = run(&mut d, &[&s]);
    assert_eq!(seen, vec![Seen::T(c.as_bytes().to_vec())]);
    assert_eq!(skipped, 1);
}

#[test]
fn full_buffer_of_noise_keeps_memory_bounded() {
    // Worst case: every byte a plausible B0h header prefix.
    let mut s = Vec::new();
    while s.len() < 20_000 {
        s.extend_from_slice(&[0x02, 0x80, 0x26, 0x03, 0xB0, 0x91, 0x41]);
    }
    let mut d = Decoder::default();
    let (seen, _) = run(&mut d, &[&s]);
    assert!(seen.iter().all(|x| *x == Seen::Crc));
    assert!(d.buffered() <= Decoder::CAPACITY);
}

fn stream_strategy() -> impl Strategy<Value = Vec<u8>> {
    let piece = prop_oneof![
        Just(a0()),
        (1usize..402, any::<u16>()).prop_map(|(n, w)| b0(n, w)),
        Just(vec![0x06]),
        Just(vec![0x15]),
        prop::collection::vec(any::<u8>(), 0..40),
        // A plausible header with garbage (truncated telegram).
        prop::collection::vec(any::<u8>(), 0..20).prop_map(|mut g| {
            let mut v = vec![0x02, 0x80, 0xD6, 0x02, 0xB0, 0x69, 0x41];
            v.append(&mut g);
            v
        }),
        // A corrupted telegram.
        (1usize..50, any::<usize>(), 1u8..=255).prop_map(|(n, i, x)| {
            let mut t = b0(n, 0x0280);
            let k = i % t.len();
            t[k] ^= x;
            t
        }),
    ];
    prop::collection::vec(piece, 0..12).prop_map(|v| v.concat())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// Any chunking of a byte stream gives the same telegrams, ACK/NAK and CRC errors, and the
    /// same number of skipped bytes.
    #[test]
    fn any_chunking_gives_the_same_telegrams(
        stream in stream_strategy(),
        cuts in prop::collection::vec(any::<usize>(), 0..30),
    ) {
        let mut whole = Decoder::default();
        let reference = run(&mut whole, &[&stream]);
        let mut cut: Vec<usize> = cuts.iter().map(|c| c % (stream.len() + 1)).collect();
        cut.sort_unstable();
        let mut chunks = Vec::new();
        let mut prev = 0;
        for c in cut {
            chunks.push(&stream[prev..c]);
            prev = c;
        }
        chunks.push(&stream[prev..]);
        let mut parted = Decoder::default();
        prop_assert_eq!(run(&mut parted, &chunks), reference);
        prop_assert_eq!(parted.stats(), whole.stats());
    }

    /// Valid telegrams separated by noise that contains no STX are all found.
    #[test]
    fn telegrams_between_stx_free_noise_are_found(
        n in prop::collection::vec(1usize..402, 1..6),
        noise in prop::collection::vec(any::<u8>().prop_filter("no STX/ACK/NAK", |b| *b != 2 && *b != 6 && *b != 0x15), 0..30),
    ) {
        let mut s = Vec::new();
        let mut want = Vec::new();
        for k in n {
            s.extend(&noise);
            let t = b0(k, 0x8002);
            want.push(Seen::T(t.clone()));
            s.extend(t);
        }
        let mut d = Decoder::default();
        prop_assert_eq!(run(&mut d, &[&s]).0, want);
    }
}
