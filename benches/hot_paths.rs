//! Criterion benches of the hot paths. `dqaas bench` times the same workloads
//! (`dqaas::bench`) with the same allocator, so the two always measure the same code.
#![allow(missing_docs)] // criterion_group! generates an undocumented function.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use dqaas::bench::{CdsShapes, CdsUpdateWorkload, DtwWorkload, EnvWorkload, UpdateWorkload};
use dqaas::demo::format;
use dqaas::tasks::chase::{record_demos, ChaseSpec};
use std::hint::black_box;

#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn env_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("chase_env");
    let mut w = EnvWorkload::new(256);
    g.throughput(Throughput::Elements(256));
    g.bench_function("step_256_episodes", |b| b.iter(|| black_box(w.step())));
    g.finish();
}

fn dtw_align(c: &mut Criterion) {
    let mut g = c.benchmark_group("dtw");
    for (n, m, d) in [(85, 85, 4), (150, 150, 6), (300, 300, 6)] {
        let w = DtwWorkload::new(n, m, d);
        g.bench_function(format!("align_{n}x{m}x{d}"), |b| {
            b.iter(|| black_box(w.run()))
        });
    }
    g.finish();
}

fn update(c: &mut Criterion) {
    let mut g = c.benchmark_group("update_2_agents");
    g.sample_size(20);
    for (name, n) in [
        ("32_transitions", 32),
        ("32_episodes_x_150_steps", 32 * 150),
    ] {
        let mut w = UpdateWorkload::new(n);
        g.bench_function(name, |b| b.iter(|| w.run()));
    }
    g.finish();
}

fn cds_update(c: &mut Criterion) {
    let mut g = c.benchmark_group("cds_update");
    g.sample_size(20);
    for (name, shapes) in [
        ("4v8_8_episodes_x_86_steps", CdsShapes::Football4v8),
        ("2v2_8_episodes_x_86_steps", CdsShapes::Football2v2),
    ] {
        let mut w = CdsUpdateWorkload::new(shapes);
        g.bench_function(name, |b| b.iter(|| w.run()));
    }
    g.finish();
}

fn demo_load(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demos.dqd");
    let data = record_demos(&ChaseSpec::default(), 500, 0, &mut |_| {})
        .unwrap()
        .data;
    format::save(&data, &path).unwrap();
    c.bench_function("demos/load_500_episodes", |b| {
        b.iter_batched(
            || (),
            |_| black_box(format::load(&path).unwrap()),
            BatchSize::SmallInput,
        )
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default();
    targets = env_step, dtw_align, update, cds_update, demo_load
}
criterion_main!(benches);
