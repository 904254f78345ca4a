//! Criterion benchmark of the smooth particle-mesh Ewald sum (`stokes::Spme::apply`) against the
//! direct Hasimoto–Ewald sum (`stokes::DirectEwald::apply`) for N = 500 … 16000 random point forces
//! (zero net force) in the channel box 32 × 9 × 12 a at a requested relative tolerance of 1e-4, each
//! with its balanced parameters.
//!
//! Before the criterion runs it prints one table row per N: the SPME parameters, the SPME time
//! (sequential and two threads, best of several runs), the direct time at the same tolerance and
//! both errors (max-norm over |u|max) against a reference: a direct sum at 1e-10 for N ≤ 4000, and
//! beyond that an SPME sum at 1e-9 with order 12 (marked `*`: a check of the fast sum's own
//! convergence, not against the independent reference). Direct sums run only where affordable.
//! The project's target is < 30 ms for one sequential apply on 5000 points at 1e-4; N = 5000 is
//! timed as well, and at N = 5000 the orders 4, 6, 8, 10 are compared.
use std::num::NonZeroUsize;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use hemoflux_core::stokes::{DirectEwald, EwaldParams, Parallelism, PeriodicBox, Spme, SpmeParams};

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
        .map(|_| std::array::from_fn(|i| uniform(&mut s) * l[i]))
        .collect();
    let mut f: Vec<[f64; 3]> = (0..n)
        .map(|_| std::array::from_fn(|_| uniform(&mut s) - 0.5))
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

fn rel_error(u: &[[f64; 3]], reference: &[[f64; 3]]) -> f64 {
    let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let scale = reference.iter().map(|v| norm(*v)).fold(0.0, f64::max);
    u.iter()
        .zip(reference)
        .map(|(a, b)| norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]]))
        .fold(0.0, f64::max)
        / scale
}

/// Best wall time of `reps` runs, in ms.
fn best_ms(reps: usize, mut run: impl FnMut()) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            run();
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

const TOL: f64 = 1e-4;
const BOX: [f64; 3] = [32.0, 9.0, 12.0];

fn table() {
    let bx = PeriodicBox::new(BOX).expect("box");
    let two = Parallelism::Threads(NonZeroUsize::new(2).expect("nonzero"));
    eprintln!(
        "SPME vs direct Ewald, box {BOX:?}, tolerance {TOL:e}, zero net force\n\
         {:>6} {:>7} {:>6} {:>14} {:>3} {:>9} {:>9} {:>10} {:>10} {:>10}",
        "N", "ξ", "r_c", "grid", "p", "SPME ms", "2 thr ms", "direct ms", "SPME err", "direct err"
    );
    for n in [500usize, 1000, 2000, 4000, 5000, 8000, 16000] {
        let (x, f) = config(n, BOX);
        let p = SpmeParams::balanced(TOL, &bx, n).expect("params");
        let sp = Spme::new(bx, p).expect("spme");
        let mut u = vec![[0.0; 3]; n];
        let seq = best_ms(5, || {
            sp.apply(&x, &f, Parallelism::Sequential, &mut u)
                .expect("apply")
        });
        let mut u2 = vec![[0.0; 3]; n];
        let par = best_ms(5, || sp.apply(&x, &f, two, &mut u2).expect("apply"));
        assert_eq!(u, u2, "threads must agree bitwise");
        let (direct_ms, direct_err, reference, marker) = if n <= 4000 {
            let direct = |tol: f64| {
                let ew = DirectEwald::new(bx, EwaldParams::balanced(tol, &bx, n).expect("p"))
                    .expect("ewald");
                let mut v = vec![[0.0; 3]; n];
                let t = Instant::now();
                ew.apply(&x, &f, Parallelism::Sequential, &mut v)
                    .expect("apply");
                (t.elapsed().as_secs_f64() * 1e3, v)
            };
            let (ms, v) = direct(TOL);
            let (_, reference) = direct(1e-10);
            let e = rel_error(&v, &reference);
            (format!("{ms:10.1}"), format!("{e:10.2e}"), reference, ' ')
        } else {
            let q = SpmeParams::balanced_with_order(1e-9, &bx, n, 12).expect("params");
            let fine = Spme::new(bx, q).expect("spme");
            let mut v = vec![[0.0; 3]; n];
            fine.apply(&x, &f, Parallelism::Sequential, &mut v)
                .expect("apply");
            (format!("{:>10}", "-"), format!("{:>10}", "-"), v, '*')
        };
        let err = rel_error(&u, &reference);
        eprintln!(
            "{n:>6} {:>7.3} {:>6.2} {:>14} {:>3} {seq:>9.1} {par:>9.1} {direct_ms} {err:>9.2e}{marker} {direct_err}",
            p.xi,
            p.r_cut,
            format!("{:?}", p.grid),
            p.order
        );
    }
}

fn bench(c: &mut Criterion) {
    table();
    // The default order's measurement: each order with its balanced ξ at N = 5000.
    {
        let bx = PeriodicBox::new(BOX).expect("box");
        let (x, f) = config(5000, BOX);
        for order in [4, 6, 8, 10] {
            let p = SpmeParams::balanced_with_order(TOL, &bx, 5000, order).expect("p");
            let sp = Spme::new(bx, p).expect("spme");
            let mut u = vec![[0.0; 3]; 5000];
            let ms = best_ms(5, || {
                sp.apply(&x, &f, Parallelism::Sequential, &mut u)
                    .expect("a")
            });
            eprintln!(
                "N = 5000, order {order}: ξ {:.3}, r_c {:.2}, grid {:?}: {ms:.1} ms",
                p.xi, p.r_cut, p.grid
            );
        }
    }
    let bx = PeriodicBox::new(BOX).expect("box");
    let mut group = c.benchmark_group("spme/apply, tol 1e-4, box 32x9x12, sequential");
    group.sample_size(10);
    for n in [500usize, 1000, 2000, 4000, 5000, 8000, 16000] {
        let (x, f) = config(n, BOX);
        let sp = Spme::new(bx, SpmeParams::balanced(TOL, &bx, n).expect("params")).expect("spme");
        let mut out = vec![[0.0; 3]; n];
        group.bench_function(format!("N = {n}"), |b| {
            b.iter(|| {
                sp.apply(&x, &f, Parallelism::Sequential, &mut out)
                    .expect("apply");
                out[0][0]
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
