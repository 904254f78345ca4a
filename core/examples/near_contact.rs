//! Near contact, error beside time: two equal spheres squeezed together at surface gap ε a in free
//! space, and a sphere pushed toward the wall of the periodic box, each against Brenner's (1961)
//! exact series; the spheres' meshes uniform or graded toward the gap
//! ([`hemoflux_core::geometry::graded_icosphere`]).
//!
//! `cargo run --release -p hemoflux-core --example near_contact -- [pair | wall] [FINEST GRADING]
//! [L SPACING]`: FINEST is the finest edge over √ε (default 0.075), GRADING the growth of edges with
//! distance (default 0.3), L the wall box's side and height (default 8), SPACING its wall spacing
//! (default 1/32). Prints one markdown row per case.
use std::f64::consts::PI;
use std::time::Instant;

use hemoflux_core::bim::coupling::LateralMean;
use hemoflux_core::bim::periodic::{xi_for_box, Body, RigidSystem};
use hemoflux_core::bim::reference::{
    brenner_normal, squeeze_resistance, CONTACT_FINEST, CONTACT_GRADING,
};
use hemoflux_core::bim::wall::WallOperator;
use hemoflux_core::geometry::graded_icosphere;
use hemoflux_core::stokes::{DirectEwald, EwaldParams, PeriodicBox};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let case = args.first().map_or("pair", String::as_str);
    let number = |i: usize, default: f64| {
        args.get(i)
            .map_or(default, |a| a.parse().expect("numbers after the case"))
    };
    let (fine, grading) = (number(1, CONTACT_FINEST), number(2, CONTACT_GRADING));
    println!(
        "| case | gap (a) | mesh | vertices | computed | Brenner | error | iterations | seconds |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for gap in [0.1f64, 0.03, 0.01] {
        let t0 = Instant::now();
        let finest = fine * gap.sqrt();
        let (lam, its, nv, exact, what) = if case == "wall" {
            let (lat, spacing) = (number(3, 8.0), number(4, 1.0 / 32.0));
            let (lam, its, nv) = wall_squeeze(gap, lat, spacing, finest, grading);
            let what = format!("sphere toward the wall, box {lat}³, wall spacing {spacing}");
            (lam, its, nv, brenner_normal(1.0 + gap, true).unwrap(), what)
        } else {
            let (lam, its, nv) = squeeze_resistance(gap, 3, finest, grading).unwrap();
            let what = "two spheres squeezed".to_string();
            (
                lam,
                its,
                nv,
                brenner_normal(1.0 + 0.5 * gap, false).unwrap(),
                what,
            )
        };
        println!(
            "| {what} | {gap} | level 3, finest {finest:.4}, grading {grading} | {nv} | {lam:.3} | {exact:.3} | {:+.2} % | {its} | {:.1} |",
            100.0 * (lam / exact - 1.0),
            t0.elapsed().as_secs_f64()
        );
    }
}

/// λ⊥ of a unit sphere at gap `gap` over the wall of an L³ periodic box, its mesh graded toward the
/// wall: (λ, iterations, vertices).
fn wall_squeeze(
    gap: f64,
    lat: f64,
    spacing: f64,
    finest: f64,
    grading: f64,
) -> (f64, usize, usize) {
    let h = 1.0 + gap;
    let bx = PeriodicBox::new([lat, lat, lat]).unwrap();
    let params = EwaldParams::from_tolerance(1e-6, xi_for_box(lat * lat * lat)).unwrap();
    let ewald = DirectEwald::new(bx, params).unwrap();
    let wall = WallOperator::new(bx, spacing, 1e-10).unwrap();
    let c = [0.5 * lat, 0.5 * lat, h];
    let mesh = graded_icosphere(3, [0.0, 0.0, -1.0], finest, grading)
        .unwrap()
        .translated(c);
    let nv = mesh.n_vertices();
    let body = Body { mesh, center: c };
    let sys = RigidSystem::with_wall(
        vec![body],
        ewald,
        std::sync::Arc::new(wall),
        LateralMean::Kept,
    )
    .unwrap();
    let m = sys
        .mobility(&[[0.0, 0.0, -1.0]], &[[0.0; 3]], &|_| [0.0; 3])
        .unwrap();
    (1.0 / (6.0 * PI * -m.bodies[0].0[2]), m.iterations, nv)
}
