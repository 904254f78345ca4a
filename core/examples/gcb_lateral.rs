//! How wide a box Goldman, Cox & Brenner's tangential functions need: Ft* and Tt* of a sphere at
//! height h over the wall of an L × L × L_z box, for growing L, with the laterally uniform flow of
//! the periodic kernels kept or excluded (docs/bim-spec.md "Motion parallel to the wall"). Release:
//! `cargo run --release -p hemoflux-core --example gcb_lateral -- H LZ SPACING LEVEL L...`.
use std::f64::consts::PI;
use std::time::Instant;

use hemoflux_core::bim::coupling::LateralMean;
use hemoflux_core::bim::reference::sphere_over_wall;

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("numbers"))
        .collect();
    let (h, lz, spacing, level) = (args[0], args[1], args[2], args[3] as u32);
    println!("| L | lateral mean | Ft* | Tt* | iterations | seconds |");
    println!("|---|---|---|---|---|---|");
    for &lat in &args[4..] {
        for mean in [LateralMean::Kept, LateralMean::Excluded] {
            let t0 = Instant::now();
            let sys = sphere_over_wall(lat, lz, h, spacing, level, mean).unwrap();
            let a = sys
                .mobility(&[[1.0, 0.0, 0.0]], &[[0.0; 3]], &|_| [0.0; 3])
                .unwrap();
            let b = sys
                .mobility(&[[0.0; 3]], &[[0.0, 1.0, 0.0]], &|_| [0.0; 3])
                .unwrap();
            let m = [
                [a.bodies[0].0[0], b.bodies[0].0[0]],
                [a.bodies[0].1[1], b.bodies[0].1[1]],
            ];
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            let ft = m[1][1] / det / (6.0 * PI);
            let tt = m[1][0] / det / (8.0 * PI);
            println!(
                "| {lat} | {mean:?} | {ft:.4} | {tt:.4} | {} | {:.1} |",
                a.iterations + b.iterations,
                t0.elapsed().as_secs_f64()
            );
        }
    }
}
