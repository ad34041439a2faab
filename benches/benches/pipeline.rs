//! The whole pipeline per scan (sensor model, FSG, free-space veto, WLSM and the alternative
//! odometry, extraction and the EKF step every 10th scan), averaged over whole simulated runs:
//! one iteration is a complete run, its throughput the number of scans. The pipeline's
//! construction (tens of MB of preallocated buffers with local maps) is not per-scan work: it is
//! done in criterion's untimed setup (`iter_batched`), for every mode alike.

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use fsg_core::{Pipeline, PipelineConfig};
use fsg_sim::{Frame, Scenario, Simulator};

fn frames(name: &str) -> (Scenario, Vec<Frame>) {
    let scenario = Scenario::preset(name).unwrap();
    let frames = Simulator::new(scenario.clone(), 1).run_all();
    (scenario, frames)
}

fn pipeline(c: &mut Criterion) {
    let mut g = c.benchmark_group("pipeline");
    g.sample_size(10);
    for name in ["corridor-people", "poor-odometry-loop"] {
        let (scenario, frames) = frames(name);
        g.throughput(Throughput::Elements(frames.len() as u64));
        for (mode, base) in [
            ("paper", PipelineConfig::paper()),
            ("hierarchical", PipelineConfig::hierarchical()),
            ("baseline", PipelineConfig::baseline()),
        ] {
            let config = scenario.configure(base);
            g.bench_function(format!("{name}/{mode}"), |b| {
                b.iter_batched(
                    || Pipeline::new(config.clone()).unwrap(),
                    |mut p| {
                        for f in &frames {
                            black_box(p.step_words(&f.words, f.stamp, Some(f.odometry)).unwrap());
                        }
                        black_box(p.finish().unwrap());
                        // Returned so that its deallocation is not timed either.
                        p
                    },
                    // One pipeline (tens of MB) alive at a time.
                    BatchSize::PerIteration,
                )
            });
        }
    }
    g.finish();
}

criterion_group!(benches, pipeline);
criterion_main!(benches);
