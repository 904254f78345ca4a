//! Speed against error of the theory solver: assembly and solve times at element sizes a/8 … a/32
//! beside the error of each against an a/64 reference, on the synthetic tables of `examples/` at
//! Lz = 12, Ht = 0.2, once at the default integration step and once with the step refined with the
//! mesh. Run with `cargo run --release -p hemoflux-core --example theory_bench`; the tables go into
//! `docs/benchmarks.md`.
use std::time::Instant;

use hemoflux_core::theory::mesh::Mesh;
use hemoflux_core::theory::{synthetic, FlowKind, PreparedTheory, RbcSolution};

fn best_of<T>(n: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..n {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (best, out.expect("n ≥ 1"))
}

fn l2_difference(a: &RbcSolution, reference: &RbcSolution) -> f64 {
    let ma = Mesh::from_nodes(a.z.clone());
    let mr = Mesh::from_nodes(reference.z.clone());
    let mut e2 = 0.0;
    for e in 0..mr.n {
        for (z, w) in mr.element_rule(e, 4, false) {
            let d = ma.eval(&a.phi, z) - mr.eval(&reference.phi, z);
            e2 += w * d * d;
        }
    }
    (e2 / 6.0).sqrt()
}

fn main() {
    let ht = 0.2;
    println!("## Mesh refinement at the default integration step (0.05 a)\n");
    table(ht, |h| {
        let mut input = synthetic::input(12.0, FlowKind::Poiseuille, None);
        input.element_size = h;
        input
    });
    println!("\n## Mesh and integration step refined together (step = 0.8 × element)\n");
    table(ht, |h| {
        let mut input = synthetic::input(12.0, FlowKind::Poiseuille, None);
        input.element_size = h;
        input.integration_step = 0.8 * h;
        input
    });
}

fn table(ht: f64, input_at: impl Fn(f64) -> hemoflux_core::theory::TheoryInput) {
    let reference = PreparedTheory::new(&input_at(1.0 / 64.0)).unwrap();
    let ref_sol = reference.predict(ht, 0.0).unwrap();
    println!(
        "Reference a/64: l = {:.5} a, centerline φ {:.5}.\n",
        ref_sol.summary.cfl_thickness_a, ref_sol.summary.centerline_phi
    );
    println!("| element | assembly ms | solve ms (1 Ht) | scan ms (10 Ht) | l (a) | l error | φ L2 error (rms) | centerline φ error |");
    println!("|---|---|---|---|---|---|---|---|");
    for inv in [8u32, 16, 32] {
        let input = input_at(1.0 / inv as f64);
        let (t_asm, prepared) = best_of(5, || PreparedTheory::new(&input).unwrap());
        let (t_solve, sol) = best_of(5, || prepared.predict(ht, 0.0).unwrap());
        let hts: Vec<f64> = (0..10).map(|k| 0.1 + 0.02 * k as f64).collect();
        let (t_scan, _) = best_of(3, || {
            hts.iter()
                .map(|&h| prepared.predict(h, 0.0).unwrap().summary.cfl_thickness_a)
                .collect::<Vec<_>>()
        });
        let s = &sol.summary;
        println!(
            "| a/{inv} | {:.1} | {:.1} | {:.1} | {:.4} | {:.2e} | {:.2e} | {:.2e} |",
            1e3 * t_asm,
            1e3 * t_solve,
            1e3 * t_scan,
            s.cfl_thickness_a,
            (s.cfl_thickness_a - ref_sol.summary.cfl_thickness_a).abs(),
            l2_difference(&sol.rbc, &ref_sol.rbc),
            (s.centerline_phi - ref_sol.summary.centerline_phi).abs()
        );
    }
}
