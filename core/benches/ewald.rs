//! Criterion benchmark of the direct Hasimoto–Ewald sum (`stokes::DirectEwald::apply`) for 300, 1000
//! and 3000 random point forces (zero net force) in the default channel box 32 × 9 × 12 a, at a
//! requested tolerance of 1e-6 with the balanced ξ, sequential and on two threads. Before timing, each
//! size prints its parameters and its max-norm velocity error relative to |u|max against a 1e-12 run,
//! so speed sits next to error.
use criterion::{criterion_group, criterion_main, Criterion};
use hemoflux_core::stokes::{DirectEwald, EwaldParams, Parallelism, PeriodicBox};

/// Deterministic uniform numbers in [0, 1) (xorshift64*).
fn uniform(state: &mut u64) -> f64 {
    *state ^= *state >> 12;
    *state ^= *state << 25;
    *state ^= *state >> 27;
    (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
}

type Config = (Vec<[f64; 3]>, Vec<[f64; 3]>);

fn config(n: usize, l: [f64; 3]) -> Config {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let x: Vec<[f64; 3]> = (0..n)
        .map(|_| {
            [
                uniform(&mut s) * l[0],
                uniform(&mut s) * l[1],
                uniform(&mut s) * l[2],
            ]
        })
        .collect();
    let mut f: Vec<[f64; 3]> = (0..n)
        .map(|_| {
            [
                uniform(&mut s) - 0.5,
                uniform(&mut s) - 0.5,
                uniform(&mut s) - 0.5,
            ]
        })
        .collect();
    let mut mean = [0.0; 3];
    for fi in &f {
        for i in 0..3 {
            mean[i] += fi[i] / n as f64;
        }
    }
    for fi in &mut f {
        for i in 0..3 {
            fi[i] -= mean[i];
        }
    }
    (x, f)
}

fn bench(c: &mut Criterion) {
    let l = [32.0, 9.0, 12.0];
    let bx = PeriodicBox::new(l).expect("box");
    let mut group = c.benchmark_group("ewald/direct apply, tol 1e-6, box 32x9x12");
    group.sample_size(10);
    for n in [300usize, 1000, 3000] {
        let (x, f) = config(n, l);
        let run = |tol: f64| {
            let p = EwaldParams::balanced(tol, &bx, n).expect("params");
            let ew = DirectEwald::new(bx, p).expect("ewald");
            let mut u = vec![[0.0; 3]; n];
            ew.apply(&x, &f, Parallelism::Sequential, &mut u)
                .expect("apply");
            (ew, u)
        };
        let (ew, u) = run(1e-6);
        let (_, reference) = run(1e-12);
        let scale = reference
            .iter()
            .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
            .fold(0.0, f64::max);
        let err = u
            .iter()
            .zip(&reference)
            .map(|(a, b)| {
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
            .fold(0.0, f64::max)
            / scale;
        let p = ew.params();
        eprintln!(
            "N = {n}: ξ {:.3}/a, r_c {:.2} a, k_max {:.2}/a, {} waves, {} image shifts; \
             relative error vs tol 1e-12: {err:.3e}",
            p.xi,
            p.r_cut,
            p.k_max,
            ew.n_waves(),
            ew.n_images()
        );
        let mut out = vec![[0.0; 3]; n];
        let two = Parallelism::Threads(std::num::NonZeroUsize::new(2).expect("nonzero"));
        for (name, par) in [("sequential", Parallelism::Sequential), ("2 threads", two)] {
            group.bench_function(format!("N = {n}, {name}"), |b| {
                b.iter(|| {
                    ew.apply(&x, &f, par, &mut out).expect("apply");
                    out[0][0]
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
