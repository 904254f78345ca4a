//! Rough contact of two spheres in simple shear (docs/collision.md "Rough contact"): for each mesh
//! level and roughness ε_r, the streamline the pair leaves on after a contact (the smooth pass
//! through gap ε_r with the line of centres along the gradient, run from there to x = 8), the
//! rough passes from two incoming offsets below it, and a smooth pass's return to its own offset.
//! Speed beside the numbers: seconds and mobility solves of each run.
//!
//! `cargo run --release -p hemoflux-core --example rough_spheres -- LEVELS [rough]`: LEVELS
//! comma-separated (default 1,2); with `rough` the rough passes too (slower: the contact's onset
//! and release take short steps).

use std::time::Instant;

use hemoflux_core::scene::sphere_pair::{run, SpherePair};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let levels: Vec<u32> = args
        .first()
        .map_or("1,2", String::as_str)
        .split(',')
        .map(|s| s.parse().expect("LEVELS: comma-separated integers"))
        .collect();
    let rough = args.iter().any(|a| a == "rough");
    println!("| level | ε_r | y_c (leaving offset at x = 8) | s | solves | rough from y = 0.1: end, Δ | s | solves |");
    println!("|---|---|---|---|---|---|---|---|");
    for &level in &levels {
        for eps in [0.2, 0.1, 0.05, 0.02] {
            let mut grazing = SpherePair::new([0.0, 0.0], None);
            grazing.level = level;
            grazing.start = [0.0, 2.0 + eps, 0.0];
            let t = Instant::now();
            let g = match run(&grazing) {
                Ok(g) => g,
                Err(e) => {
                    println!("| {level} | {eps} | {e} | | | | | |");
                    continue;
                }
            };
            let (gs, gn) = (t.elapsed().as_secs_f64(), g.solves);
            let mut row = format!("| {level} | {eps} | {:.5} | {gs:.1} | {gn} |", g.end[1]);
            if rough {
                let mut p = SpherePair::new([0.1, 0.0], Some(eps));
                p.level = level;
                let t = Instant::now();
                match run(&p) {
                    Ok(r) => row.push_str(&format!(
                        " {:.5}, {:+.5} (against y_c {:+.1e}) | {:.1} | {} |",
                        r.end[1],
                        r.end[1] - 0.1,
                        r.end[1] - g.end[1],
                        t.elapsed().as_secs_f64(),
                        r.solves
                    )),
                    Err(e) => row.push_str(&format!(" {e} | | |")),
                }
            } else {
                row.push_str(" | | |");
            }
            println!("{row}");
        }
    }
    let mut smooth = SpherePair::new([1.8, 0.0], None);
    for &level in &levels {
        smooth.level = level;
        let t = Instant::now();
        match run(&smooth) {
            Ok(r) => println!(
                "smooth pass, level {level}, from y = 1.8: ends at y = {:.6} (min gap {:.4}), {:.1} s, {} solves",
                r.end[1],
                r.min_gap,
                t.elapsed().as_secs_f64(),
                r.solves
            ),
            Err(e) => println!("smooth pass, level {level}: {e}"),
        }
    }
}
