//! Membrane benchmarks, speed next to error.
//!
//! Before the criterion runs it prints the spherical capsule in shear (neo-Hookean, Ca_G = 0.01,
//! default step) at levels 2–4: vertices, the step, milliseconds per Heun step (two single-layer
//! applications, all cores; from a run of 0.05 strain units), and at levels 2 and 3 the error of the
//! steady Taylor D (strain 1.5) against small-deformation theory, (25/12) Ca_G.
//!
//! Then the red blood cell in shear (Ca = 1: Skalak with Ks = 100 µγ̇a, bending 3.3e-3 Gs a²) at
//! levels 2–4: vertices, the step and milliseconds per step (from 0.02 strain units), beside the
//! capsule's error at the same level.
//!
//! Then one red blood cell in the walled 32 × 9 × 12 channel (the lift scene, Ca = 1, z0 = 2) at each
//! fidelity tier: setup seconds (the wall's FFT factorization and the particle-mesh setup), and
//! milliseconds per ROS2 step (two channel velocity evaluations and two implicit solves), from the
//! difference of two short runs.
//!
//! Criterion then times one local-correction single layer and one membrane force evaluation at
//! level 3.
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use hemoflux_core::bim::cell::{small_deformation_d, CellRun, DEFAULT_CFL};
use hemoflux_core::bim::single_layer::apply_local;
use hemoflux_core::geometry::shapes::sphere;
use hemoflux_core::membrane::{Law, Membrane};

fn capsule_table() {
    let law = Law::NeoHookean { es: 3.0 };
    println!("| capsule level | vertices | dt | ms per step | error of D at Ca_G = 0.01 |");
    println!("|---|---|---|---|---|");
    for level in [2, 3, 4] {
        let run = |strain| {
            CellRun::capsule(law, 0.01, level, strain, DEFAULT_CFL)
                .run()
                .unwrap()
        };
        let t0 = Instant::now();
        let short = run(0.05);
        let per_step = t0.elapsed().as_secs_f64() / short.steps as f64;
        let error = if level <= 3 {
            let r = run(1.5);
            format!(
                "{:+.2e}",
                r.last.taylor_d / small_deformation_d(law, 0.01) - 1.0
            )
        } else {
            "(not run: about 20 minutes)".to_string()
        };
        println!(
            "| {level} | {} | {:.2e} | {:.1} | {error} |",
            short.vertices,
            short.dt,
            per_step * 1e3
        );
    }
}

fn rbc_table() {
    println!("| RBC level | vertices | dt | ms per step |");
    println!("|---|---|---|---|");
    for level in [2, 3, 4] {
        let t0 = Instant::now();
        let r = CellRun::rbc_in_shear(1.0, level, 0.02, DEFAULT_CFL)
            .run()
            .unwrap();
        let per_step = t0.elapsed().as_secs_f64() / r.steps as f64;
        println!(
            "| {level} | {} | {:.2e} | {:.1} |",
            r.vertices,
            r.dt,
            per_step * 1e3
        );
    }
}

fn channel_table() {
    use hemoflux_core::bim::wall::WallCache;
    use hemoflux_core::scene::lift::LiftRun;
    use hemoflux_core::scene::Fidelity;
    println!("| tier | vertices | wall nodes | dt | setup s | ms per step |");
    println!("|---|---|---|---|---|---|");
    for fidelity in [Fidelity::Draft, Fidelity::Standard, Fidelity::Fine] {
        let run = |t_star| {
            let walls = WallCache::new();
            let t0 = Instant::now();
            let r = LiftRun {
                t_star_max: t_star,
                ..LiftRun::new(12.0, 1.0, 2.0, fidelity)
            }
            .run(&walls)
            .unwrap();
            (r, t0.elapsed().as_secs_f64())
        };
        let (short, t_short) = run(1e-9);
        let (long, t_long) = run(0.15);
        let per_step = (t_long - t_short) / (long.steps - short.steps) as f64;
        println!(
            "| {fidelity:?} | {} | {} | {:.2e} | {:.1} | {:.0} |",
            long.vertices,
            long.wall_nodes,
            long.dt,
            t_short - per_step,
            per_step * 1e3
        );
    }
}

/// Two cells passing in the channel, the quick pair of the tests (L_z = 12, Ca = 1, z0 = 4, δz = 2.5,
/// δy = 0, δx = δx_end = 4) on each tier: cost of the pair and of its two lone lifts, and Δ beside the
/// standard tier's.
fn collision_table() {
    use hemoflux_core::bim::wall::WallCache;
    use hemoflux_core::scene::collision::{CollisionRun, LiftCache, Pair};
    use hemoflux_core::scene::Fidelity;
    println!("| pair | tier | steps | ms per step | pair s | references s | Δ_c | Δ_w |");
    println!("|---|---|---|---|---|---|---|---|");
    // The quick pairs: cells at z0 = 4, δz = 2.5; platelets at z0 = 4.5, δz = 1 (closer, for the
    // platelets' size); δx = δx_end = 4.
    let quick = [(Pair::Cc, 4.0, 2.5), (Pair::Pp, 4.5, 1.0)];
    for ((pair, z0, dz), fidelity) in quick
        .into_iter()
        .flat_map(|q| [Fidelity::Draft, Fidelity::Standard].map(|f| (q, f)))
    {
        let run = CollisionRun {
            dx: 4.0,
            dx_end: Some(4.0),
            ..CollisionRun::new(pair, 12.0, 1.0, z0, 0.0, dz, fidelity)
        };
        let r = run.run(&WallCache::new(), &LiftCache::new()).unwrap();
        println!(
            "| {pair:?} | {fidelity:?} | {} | {:.0} | {:.1} | {:.1} | {:.4} | {:.4} |",
            r.steps,
            1e3 * r.seconds / r.steps as f64,
            r.seconds,
            r.lift_seconds,
            r.delta_near_center,
            r.delta_near_wall
        );
    }
}

fn bench(c: &mut Criterion) {
    capsule_table();
    rbc_table();
    channel_table();
    collision_table();
    let mesh = sphere(3, 1.0).unwrap();
    let f: Vec<[f64; 3]> = mesh.vertices().iter().map(|x| [x[2], 0.0, -x[0]]).collect();
    c.bench_function("single layer (local corrections), level 3", |b| {
        b.iter(|| apply_local(&mesh, &f))
    });
    let m = Membrane::new(&mesh, Law::Skalak { gs: 1.0, c: 10.0 });
    let x: Vec<[f64; 3]> = mesh
        .vertices()
        .iter()
        .map(|p| [1.1 * p[0], p[1], p[2] / 1.1])
        .collect();
    c.bench_function("Skalak forces, level 3", |b| {
        b.iter(|| m.forces(&x).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
