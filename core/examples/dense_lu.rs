//! The dense LU factorization, speed beside error: the completed double layer of a unit sphere
//! (`bim::rigid::assemble`, 3 unknowns a vertex) at icosphere levels 2 to 4, factored by
//! `Dense::lu` and solved for a smooth right-hand side; prints the order, the seconds of the
//! factorization, its rate and the relative residual ‖A x − b‖∞ / ‖b‖∞
//! (`cargo run --release -p hemoflux-core --example dense_lu -- [LEVEL ...]`).
use std::time::Instant;

use hemoflux_core::bim::rigid::assemble;
use hemoflux_core::geometry::sphere;

fn main() {
    let levels: Vec<u32> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("icosphere levels"))
        .collect();
    let levels = if levels.is_empty() {
        vec![2, 3]
    } else {
        levels
    };
    println!("| level | order | LU seconds | GFLOP/s | relative residual |");
    println!("|---|---|---|---|---|");
    for level in levels {
        let mesh = sphere(level, 1.0).expect("sphere");
        let a = assemble(&mesh, [0.0; 3]);
        let n = a.rows();
        let b: Vec<f64> = mesh
            .vertices()
            .iter()
            .flat_map(|x| [x[1], -0.5 * x[0], 0.2 + x[2] * x[2]])
            .collect();
        let t0 = Instant::now();
        let lu = a.clone().lu().expect("a regular operator");
        let seconds = t0.elapsed().as_secs_f64();
        let x = lu.solve(&b);
        let mut r = b.iter().map(|v| -v).collect::<Vec<f64>>();
        a.mul_add(&x, &mut r);
        let residual = r.iter().fold(0.0f64, |m, v| m.max(v.abs()))
            / b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let gflops = 2.0 / 3.0 * (n as f64).powi(3) / seconds / 1e9;
        println!("| {level} | {n} | {seconds:.3} | {gflops:.2} | {residual:.2e} |");
    }
}
