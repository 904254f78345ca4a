//! The geometry's vector type, measured: the free-space Stokeslet and stresslet sums over every
//! pair of a sphere's vertices, written once with the crate's `[f64; 3]` and its free functions
//! (`geometry::vec3`, `stokes::kernels`) and once with nalgebra's `Vector3<f64>`; seconds per sum
//! and the largest relative difference of the results (ARCHITECTURE.md "Linear algebra").
//!
//! `cargo run --release -p hemoflux-core --example vec3_layout [LEVEL]` (default 4: 2562 vertices).

use std::time::Instant;

use hemoflux_core::geometry::shapes::sphere;
use hemoflux_core::geometry::vec3::{add, dot, Vec3};
use hemoflux_core::stokes::kernels::{stokeslet_apply, stresslet_apply};
use nalgebra::Vector3;

/// Σ_j S(x_i − x_j)·f_j and Σ_j (q_j T(x_i − x_j) n_j), with the crate's types.
fn sums_arrays(x: &[Vec3], f: &[Vec3], n: &[Vec3]) -> Vec<Vec3> {
    x.iter()
        .enumerate()
        .map(|(i, xi)| {
            let mut u = [0.0; 3];
            for (j, xj) in x.iter().enumerate() {
                if i != j {
                    let r = [xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]];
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

fn best_of<T>(repeats: usize, mut run: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = run();
    for _ in 0..repeats {
        let t0 = Instant::now();
        out = run();
        best = best.min(t0.elapsed().as_secs_f64());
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
        .map(|p| {
            let l = dot(*p, *p).sqrt();
            [p[0] / l, p[1] / l, p[2] / l]
        })
        .collect();
    let to_na = |v: &[Vec3]| -> Vec<Vector3<f64>> {
        v.iter().map(|p| Vector3::new(p[0], p[1], p[2])).collect()
    };
    let (xn, fnn, nn) = (to_na(&x), to_na(&f), to_na(&n));
    let repeats = 5;
    let (t_arrays, u_arrays) = best_of(repeats, || sums_arrays(&x, &f, &n));
    let (t_na, u_na) = best_of(repeats, || sums_nalgebra(&xn, &fnn, &nn));
    let scale = u_arrays
        .iter()
        .map(|u| dot(*u, *u).sqrt())
        .fold(0.0, f64::max);
    let diff = u_arrays
        .iter()
        .zip(&u_na)
        .map(|(a, b)| {
            let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
            dot(d, d).sqrt()
        })
        .fold(0.0, f64::max)
        / scale;
    let bitwise = u_arrays
        .iter()
        .zip(&u_na)
        .filter(|(a, b)| a[0] == b[0] && a[1] == b[1] && a[2] == b[2])
        .count();
    let pairs = (x.len() * (x.len() - 1)) as f64;
    println!("{} vertices, {} pairs, best of {repeats}", x.len(), pairs);
    println!(
        "[f64; 3] + free functions: {:.4} s ({:.2} ns a pair)",
        t_arrays,
        1e9 * t_arrays / pairs
    );
    println!(
        "nalgebra Vector3<f64>:     {:.4} s ({:.2} ns a pair)",
        t_na,
        1e9 * t_na / pairs
    );
    println!(
        "ratio {:.3}; largest relative difference {diff:.2e}; {bitwise} of {} targets bitwise equal",
        t_na / t_arrays,
        x.len()
    );
}
