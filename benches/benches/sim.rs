//! Simulated scan generation (361 beams, ray casting with mixed-pixel footprints and people)
//! and sensor conversion of one scan (`Scan::fill_from_words`).

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use fsg_core::Scan;
use fsg_sim::{Frame, Scenario, Simulator};

fn generation(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim");
    g.throughput(Throughput::Elements(1));
    for name in ["corridor-people", "office-loops"] {
        let scenario = Scenario::preset(name).unwrap();
        let mut sim = Simulator::new(scenario.clone(), 1);
        let mut frame = Frame::with_capacity(361);
        g.bench_function(format!("next_frame/{name}"), |b| {
            b.iter(|| {
                if !sim.next_frame(&mut frame) {
                    sim = Simulator::new(scenario.clone(), 1);
                    sim.next_frame(&mut frame);
                }
                black_box(frame.words[180])
            })
        });
    }
    let mut sim = Simulator::new(Scenario::preset("corridor-people").unwrap(), 1);
    let mut frame = Frame::with_capacity(361);
    for _ in 0..400 {
        sim.next_frame(&mut frame);
    }
    let model = *sim.sensor_model();
    let mount = sim.scenario().mount;
    let mut scan = Scan::with_capacity(361);
    g.bench_function("fill_from_words/361", |b| {
        b.iter(|| {
            scan.fill_from_words(&model, &mount, black_box(&frame.words), frame.stamp)
                .unwrap();
            black_box(scan.valid_count())
        })
    });
    g.finish();
}

criterion_group!(benches, generation);
criterion_main!(benches);
