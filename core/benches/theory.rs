//! Assembly + solve of the theory at Lz = 12, a/16, on the synthetic tables.
use criterion::{criterion_group, criterion_main, Criterion};
use hemoflux_core::theory::{synthetic, FlowKind, PreparedTheory};

fn bench(c: &mut Criterion) {
    let input = synthetic::input(12.0, FlowKind::Poiseuille, None);
    c.bench_function("theory_assemble_solve_lz12_a16", |b| {
        b.iter(|| {
            PreparedTheory::new(&input)
                .unwrap()
                .predict(0.2, 0.0)
                .unwrap()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
