//! Criterion benchmarks of the theory solver on the synthetic tables at Lz = 12, a/16 (the defaults):
//! assembly + one solve, and assembly + a ten-value hematocrit scan. The error each element size gives
//! is printed by `cargo run --release -p hemoflux-core --example theory_bench` (docs/benchmarks.md).
use criterion::{criterion_group, criterion_main, Criterion};
use hemoflux_core::theory::{synthetic, FlowKind, PreparedTheory};

fn bench(c: &mut Criterion) {
    let input = synthetic::input(12.0, FlowKind::Poiseuille, None);
    c.bench_function("theory/assemble+solve, Lz 12, a/16, one Ht", |b| {
        b.iter(|| {
            PreparedTheory::new(&input)
                .unwrap()
                .predict(0.2, 0.0)
                .unwrap()
                .summary
                .cfl_thickness_a
        })
    });
    c.bench_function("theory/assemble+solve, Lz 12, a/16, ten Ht", |b| {
        b.iter(|| {
            let p = PreparedTheory::new(&input).unwrap();
            (0..10)
                .map(|k| {
                    p.predict(0.1 + 0.02 * k as f64, 0.0)
                        .unwrap()
                        .summary
                        .cfl_thickness_a
                })
                .sum::<f64>()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
