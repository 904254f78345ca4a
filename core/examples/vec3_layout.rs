//! The geometry's vector type, measured: the free-space Stokeslet and stresslet sums over every
//! pair of a sphere's vertices, written once with the crate's `[f64; 3]` and its free functions
//! (`geometry::vec3`, `stokes::kernels`) and once with nalgebra's `Vector3<f64>`; seconds per sum
//! and the largest relative difference of the results (ARCHITECTURE.md "Linear algebra").
//!
//! `cargo run --release -p hemoflux-core --example vec3_layout [LEVEL]` (default 4: 2562 vertices).

use std::time::Instant;

use hemoflux_core::geometry::shapes::sphere;
use hemoflux_core::geometry::vec3::{add, dot, scale, sub, Vec3};
use hemoflux_core::stokes::kernels::{stokeslet_apply, stresslet_apply};
use nalgebra::Vector3;

/// Σ_j S(x_i − x_j)·f_j + Σ_j (f_j T(x_i − x_j) n_j) with the crate's kernels
/// (`stokes::kernels`, called across the crate boundary).
fn sums_kernels(x: &[Vec3], f: &[Vec3], n: &[Vec3]) -> Vec<Vec3> {
    x.iter()
        .enumerate()
        .map(|(i, xi)| {
            let mut u = [0.0; 3];
            for (j, xj) in x.iter().enumerate() {
                if i != j {
                    let r = sub(*xi, *xj);
                    u = add(
                        u,
                        add(stokeslet_apply(r, f[j]), stresslet_apply(r, f[j], n[j])),
                    );
                }
            }
            u
        })
        .collect()
}

/// The same sums with `[f64; 3]` and the free functions of `geometry::vec3`, written inline as the
/// crate's own loops are (the same expressions as [`sums_nalgebra`]).
fn sums_arrays(x: &[Vec3], f: &[Vec3], n: &[Vec3]) -> Vec<Vec3> {
    x.iter()
        .enumerate()
        .map(|(i, xi)| {
            let mut u = [0.0; 3];
            for (j, xj) in x.iter().enumerate() {
                if i != j {
                    let r = sub(*xi, *xj);
                    let r2 = dot(r, r);
                    let inv_r = 1.0 / r2.sqrt();
                    let stokeslet = add(scale(inv_r, f[j]), scale(dot(r, f[j]) * inv_r / r2, r));
                    let stresslet = scale(
                        -6.0 * dot(r, f[j]) * dot(r, n[j]) / (r2 * r2 * r2.sqrt()),
                        r,
                    );
                    u = add(u, add(stokeslet, stresslet));
                }
            }
            u
        })
        .collect()
}

/// The same sums with `Vector3<f64>` and nalgebra's operations.
fn sums_nalgebra(x: &[Vector3<f64>], f: &[Vector3<f64>], n: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    x.iter()
        .enumerate()
        .map(|(i, xi)| {
            let mut u = Vector3::zeros();
            for (j, xj) in x.iter().enumerate() {
                if i != j {
                    let r = xi - xj;
                    let r2 = r.dot(&r);
                    let inv_r = 1.0 / r2.sqrt();
                    let stokeslet = f[j] * inv_r + r * (r.dot(&f[j]) * inv_r / r2);
                    let stresslet =
                        r * (-6.0 * r.dot(&f[j]) * r.dot(&n[j]) / (r2 * r2 * r2.sqrt()));
                    u += stokeslet + stresslet;
                }
            }
            u
        })
        .collect()
}

/// The best time of each of three runs over `repeats` rounds, the three taking turns within a round
/// (this machine's speed drifts by tens of percent between minutes), and each run's last result.
fn best_of_three<A, B, C>(
    repeats: usize,
    mut a: impl FnMut() -> A,
    mut b: impl FnMut() -> B,
    mut c: impl FnMut() -> C,
) -> ([f64; 3], (A, B, C)) {
    let mut best = [f64::INFINITY; 3];
    let mut out = (a(), b(), c());
    for _ in 0..repeats {
        let t0 = Instant::now();
        out.0 = a();
        best[0] = best[0].min(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        out.1 = b();
        best[1] = best[1].min(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        out.2 = c();
        best[2] = best[2].min(t0.elapsed().as_secs_f64());
    }
    (best, out)
}

fn main() {
    let level: u32 = std::env::args()
        .nth(1)
        .map_or(4, |s| s.parse().expect("LEVEL: a whole number"));
    let mesh = sphere(level, 1.0).expect("a sphere");
    let x: Vec<Vec3> = mesh.vertices().to_vec();
    let f: Vec<Vec3> = x
        .iter()
        .map(|p| [p[1] - 0.3 * p[2], 0.5 * p[0], p[0] * p[1]])
        .collect();
    let n: Vec<Vec3> = x
        .iter()
        .map(|p| scale(1.0 / dot(*p, *p).sqrt(), *p))
        .collect();
    let to_na = |v: &[Vec3]| -> Vec<Vector3<f64>> {
        v.iter().map(|p| Vector3::new(p[0], p[1], p[2])).collect()
    };
    let (xn, fn_, nn) = (to_na(&x), to_na(&f), to_na(&n));
    let repeats = 9;
    let (t, (u_kernels, u_arrays, u_na)) = best_of_three(
        repeats,
        || sums_kernels(&x, &f, &n),
        || sums_arrays(&x, &f, &n),
        || sums_nalgebra(&xn, &fn_, &nn),
    );
    let scale_u = u_arrays
        .iter()
        .map(|u| dot(*u, *u).sqrt())
        .fold(0.0, f64::max);
    let diff = u_arrays
        .iter()
        .zip(&u_na)
        .map(|(a, b)| {
            let d = sub(*a, [b[0], b[1], b[2]]);
            dot(d, d).sqrt()
        })
        .fold(0.0, f64::max)
        / scale_u;
    let same_na = u_arrays
        .iter()
        .zip(&u_na)
        .filter(|(a, b)| a[0] == b[0] && a[1] == b[1] && a[2] == b[2])
        .count();
    let same_kernels = u_kernels
        .iter()
        .zip(&u_arrays)
        .filter(|(a, b)| a == b)
        .count();
    let pairs = (x.len() * (x.len() - 1)) as f64;
    println!(
        "{} vertices, {pairs} pairs, best of {repeats} taking turns",
        x.len()
    );
    for (name, seconds) in [
        ("crate kernels (calls)", t[0]),
        ("[f64; 3], inline", t[1]),
        ("nalgebra Vector3<f64>", t[2]),
    ] {
        println!(
            "{name:24} {seconds:.4} s ({:.2} ns a pair)",
            1e9 * seconds / pairs
        );
    }
    println!(
        "nalgebra / [f64; 3]: time {:.3}, largest relative difference {diff:.2e}, {same_na} of {} targets bitwise equal",
        t[2] / t[1],
        x.len()
    );
    println!(
        "kernel calls / inline: time {:.3}, {same_kernels} of {} targets bitwise equal",
        t[0] / t[1],
        x.len()
    );
}
