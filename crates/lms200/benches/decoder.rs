//! Decoder throughput. Requirement: ≥ 100 × the 500 kBd line rate (50 kB/s), i.e. ≥ 5 MB/s.

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use lms200::{Decoder, Encoded, Event};

/// 64 real-sized B0h telegrams (361 values, with `02 80` byte pairs inside the data), each
/// preceded by an ACK + A0h, as on a 500 kBd line.
fn scan_stream() -> Vec<u8> {
    let mut s = Vec::new();
    for k in 0..64u16 {
        let mut d = 0x4169u16.to_le_bytes().to_vec();
        for i in 0..361u16 {
            let w = if i % 17 == 0 { 0x8002 } else { 500 + i * 7 + k };
            d.extend_from_slice(&w.to_le_bytes());
        }
        s.push(0x06);
        s.extend_from_slice(
            Encoded::new(0x80, 0xA0, &[0], Some(0x10))
                .unwrap()
                .as_bytes(),
        );
        s.extend_from_slice(Encoded::new(0x80, 0xB0, &d, Some(0x10)).unwrap().as_bytes());
    }
    s
}

/// Pseudo-random bytes (wrong-baud noise).
fn noise(n: usize) -> Vec<u8> {
    let mut x = 0x1234_5678_9ABC_DEF0u64;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect()
}

fn run(dec: &mut Decoder, bytes: &[u8], chunk: usize) -> u64 {
    let mut n = 0u64;
    for c in bytes.chunks(chunk) {
        dec.feed(c, |e| {
            if let Event::Telegram(t) = e {
                n += t.as_bytes().len() as u64;
            }
        });
    }
    n
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("decoder");
    let s = scan_stream();
    g.throughput(Throughput::Bytes(s.len() as u64));
    for chunk in [1usize, 64, 4096] {
        g.bench_function(format!("scans_chunk{chunk}"), |b| {
            let mut d = Decoder::default();
            b.iter(|| black_box(run(&mut d, black_box(&s), chunk)))
        });
    }
    let nz = noise(64 * 1024);
    g.throughput(Throughput::Bytes(nz.len() as u64));
    g.bench_function("noise_chunk4096", |b| {
        let mut d = Decoder::default();
        b.iter(|| black_box(run(&mut d, black_box(&nz), 4096)))
    });
    // Adversarial worst case: every 7 bytes a plausible 401-value B0h header whose CRC can only
    // fail after 812 bytes, so each input byte costs ~116 CRC steps (drop one byte and rescan).
    let mut fh = Vec::new();
    while fh.len() < 16 * 1024 {
        fh.extend_from_slice(&[0x02, 0x80, 0x26, 0x03, 0xB0, 0x91, 0x41]);
    }
    g.throughput(Throughput::Bytes(fh.len() as u64));
    g.bench_function("false_headers_chunk4096", |b| {
        let mut d = Decoder::default();
        b.iter(|| black_box(run(&mut d, black_box(&fh), 4096)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
