//! The capsule in shear against small-deformation theory, the red blood cell at rest and in shear,
//! and the typed failures of a run.

use std::f64::consts::FRAC_PI_4;

use super::cell::{small_deformation_d, CellError, CellReport, CellRun, DEFAULT_CFL};
use crate::geometry::vec3::{norm, sub};
use crate::membrane::Law;

fn run(law: Law, ca: f64, level: u32, strain: f64, cfl: f64) -> Result<CellReport, CellError> {
    CellRun::capsule(law, ca, level, strain, cfl).run()
}

/// Barthès-Biesel & Rallison's D = (25/12) Ca_G within 5 % for both laws at Ca_G = 0.01 on the
/// coarsest mesh that resolves it (level 2), the long axis near π/4, area and volume kept.
#[test]
fn capsule_deformation_at_small_capillary_number_follows_small_deformation_theory() {
    for law in [Law::NeoHookean { es: 3.0 }, Law::Skalak { gs: 1.0, c: 1.0 }] {
        let r = run(law, 0.01, 2, 0.6, DEFAULT_CFL).unwrap();
        let want = small_deformation_d(law, 0.01);
        let s = r.last;
        eprintln!(
            "{law:?}: D {:.5} (theory {want:.5}, {:+.2} %), θ {:.4} (π/4 {FRAC_PI_4:.4}), ΔA {:.1e}, ΔV {:.1e}, {} steps",
            s.taylor_d,
            100.0 * (s.taylor_d / want - 1.0),
            s.inclination_rad,
            r.max_area_change,
            r.max_volume_change,
            r.steps
        );
        assert!(
            (s.taylor_d / want - 1.0).abs() < 0.05,
            "{law:?}: D {}",
            s.taylor_d
        );
        assert!(
            (s.inclination_rad - FRAC_PI_4).abs() < 0.05,
            "{law:?}: θ {}",
            s.inclination_rad
        );
        assert!(r.max_area_change < 1e-3 && r.max_volume_change < 1e-3);
    }
}

/// A step far above the stability limit stops with a typed error naming the step, not with NaN or a
/// garbage shape.
#[test]
fn an_unstable_step_stops_the_run_and_names_the_step() {
    let e = run(Law::NeoHookean { es: 3.0 }, 0.01, 2, 1.0, 16.0).unwrap_err();
    match e {
        CellError::Unstable { step, ratio, .. } => {
            assert!(step < 50 && ratio > 0.05, "{e}");
        }
        other => panic!("expected Unstable, got {other}"),
    }
}

#[test]
fn bad_input_names_the_field() {
    let law = Law::Skalak { gs: 1.0, c: 1.0 };
    for (ca, level, strain, cfl, field) in [
        (-0.1, 2, 1.0, 2.0, "ca"),
        (f64::NAN, 2, 1.0, 2.0, "ca"),
        (0.1, 7, 1.0, 2.0, "level"),
        (0.1, 2, 0.0, 2.0, "strain"),
        (0.1, 2, 1.0, f64::INFINITY, "cfl"),
    ] {
        match run(law, ca, level, strain, cfl) {
            Err(CellError::Input { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    match run(Law::Skalak { gs: 1.0, c: -1.0 }, 0.1, 2, 1.0, 2.0) {
        Err(CellError::Input { field, .. }) => assert_eq!(field, "c"),
        other => panic!("{other:?}"),
    }
}

/// A red blood cell at rest in quiescent fluid: without bending its rest shape is force-free and it
/// does not move at all; with the seed's bending modulus and zero spontaneous curvature the
/// Evans–Fung shape is not a bending equilibrium, so it creeps, slowly, at fixed volume and nearly
/// fixed area (docs/membrane.md has the long runs).
#[test]
fn a_resting_cell_keeps_its_shape_without_bending_and_creeps_with_it() {
    use super::cell::{Background, Shape, RBC_BENDING};
    let rest = |bending| {
        CellRun {
            shape: Shape::Rbc,
            law: Law::Skalak { gs: 1.0, c: 49.5 },
            bending,
            background: Background::Quiescent,
            ca: 1.0,
            level: 2,
            strain: 1.0,
            cfl: DEFAULT_CFL,
            integrator: super::cell::Integrator::Heun,
        }
        .run()
        .unwrap()
    };
    let plain = rest(0.0);
    let bent = rest(RBC_BENDING);
    eprintln!(
        "RBC at rest, t = 1: largest displacement {:.1e} without bending, {:.1e} with (ΔA {:.1e}, ΔV {:.1e})",
        plain.max_displacement, bent.max_displacement, bent.last.area_change, bent.last.volume_change
    );
    assert!(plain.max_displacement < 1e-12, "{}", plain.max_displacement);
    assert!(bent.max_displacement > 1e-6 && bent.max_displacement < 1e-2);
    assert!(bent.last.area_change.abs() < 1e-3 && bent.last.volume_change.abs() < 1e-9);
}

/// The cell at rest: the seed's red blood cell (Skalak, Ks = 100 Gs, bending 3.3e-3 Gs a²)
/// at its equilibrium in quiescent fluid, the Evans–Fung shape relaxed at fixed volume until the
/// elastic, bending and pressure forces balance (it moves 1.7e-2 a to get there), keeps its shape
/// for 100 time units µa/Gs: largest vertex displacement below 1e-3 a (measured 1.6e-7), area and
/// volume unchanged.
#[test]
fn a_cell_at_its_equilibrium_keeps_its_shape_for_100_time_units() {
    use super::cell::{rest_shape, Shape};
    let run = CellRun::rbc_at_rest(2, 100.0);
    let eq = run.equilibrium(1e-8).unwrap();
    let rest = rest_shape(Shape::Rbc, 2).unwrap();
    let shift = eq
        .mesh
        .vertices()
        .iter()
        .zip(rest.vertices())
        .map(|(x, x0)| norm(sub(*x, *x0)))
        .fold(0.0, f64::max);
    let r = run.run_from(Some(&eq.mesh)).unwrap();
    eprintln!(
        "RBC at its equilibrium ({} iterations, residual {:.1e}, {:.2e} a from Evans–Fung, pressure {:.3e}): largest displacement {:.1e} over t = 100 ({} steps), ΔA {:.1e}, ΔV {:.1e}",
        eq.iterations, eq.residual, shift, eq.pressure, r.max_displacement, r.steps, r.max_area_change, r.max_volume_change
    );
    assert!(shift > 1e-2 && shift < 3e-2, "{shift}");
    assert!(r.max_displacement < 1e-3, "{}", r.max_displacement);
    assert!(r.max_area_change < 1e-6 && r.max_volume_change < 1e-9);
}

/// A red blood cell in shear at Ca = 1 runs with area and volume kept (area modulus 100 µγ̇a).
#[test]
fn a_cell_in_shear_keeps_area_and_volume() {
    let r = CellRun::rbc_in_shear(1.0, 2, 1.0, DEFAULT_CFL)
        .run()
        .unwrap();
    eprintln!(
        "RBC in shear, Ca = 1, strain 1: D {:.3}, ΔA {:.1e}, ΔV {:.1e}, {} steps",
        r.last.taylor_d, r.max_area_change, r.max_volume_change, r.steps
    );
    assert!(r.max_area_change < 5e-3 && r.max_volume_change < 1e-9);
    assert!(r.last.taylor_d > 0.0 && r.last.taylor_d.is_finite());
}

/// The ROS2 W-method on the stiff membrane: a Skalak capsule with C = 50 (area modulus 101 Gs) at
/// Ca = 0.1, where Heun's step is 1.1e-3 at level 1. With a vanishing mobility ROS2 is Heun's
/// method (W = I, so k₁ = u₀ and x + (3/2)dt k₁ + (1/2)dt k₂ = x + (dt/2)(u₀ + u₁)). With the
/// default mobility it runs stably at 23 times Heun's step, where Heun itself stops as unstable;
/// its D lies above Heun's by an amount that falls with the step but slowly (order reduction: the
/// area modes are slaved to the shear deformation and the approximate W tracks their moving
/// equilibrium to first order). Measured, level 1, strain 1.5: Heun 0.097481; ROS2 at dt 0.025,
/// 0.01, 0.004: 0.099045 (+1.6 %), 0.098653 (+1.2 %), 0.098160 (+0.7 %). On level 2 over 4 strain
/// units (docs/membrane.md) the gap is 0.5 % at dt 0.02 and 0.08 % at 0.00125.
#[test]
fn ros2_steps_the_stiff_membrane_far_beyond_the_explicit_limit() {
    use super::cell::{Integrator, ROS2_MOBILITY};
    let law = Law::Skalak { gs: 1.0, c: 50.0 };
    let base = CellRun::capsule(law, 0.1, 1, 1.5, DEFAULT_CFL);
    let heun = base.run().unwrap();
    let ros2 = |mobility: f64, dt: f64| {
        CellRun {
            integrator: Integrator::Ros2 { mobility, dt },
            ..base
        }
        .run()
        .unwrap()
    };
    let same_as_heun = ros2(1e-12, heun.dt);
    let gap = (same_as_heun.last.taylor_d - heun.last.taylor_d).abs();
    assert_eq!(same_as_heun.steps, heun.steps);
    assert!(gap < 1e-10, "ROS2 with m → 0 is Heun: {gap:e}");
    let (coarse, fine) = (ros2(ROS2_MOBILITY, 0.025), ros2(ROS2_MOBILITY, 0.01));
    let explicit = CellRun {
        cfl: DEFAULT_CFL * 0.025 / heun.dt,
        ..base
    }
    .run();
    let rel = |r: &CellReport| r.last.taylor_d / heun.last.taylor_d - 1.0;
    eprintln!(
        "Heun dt {:.2e}: D {:.6} ({} steps); ROS2 dt 0.025: D {:.6} ({:+.2e}); dt 0.01: {:.6} ({:+.2e}); Heun at dt 0.025: {:?}",
        heun.dt, heun.last.taylor_d, heun.steps, coarse.last.taylor_d, rel(&coarse), fine.last.taylor_d, rel(&fine), explicit.as_ref().err()
    );
    assert!(0.025 / heun.dt > 20.0);
    assert!(
        rel(&coarse).abs() < 0.02,
        "ROS2 D off by {:e}",
        rel(&coarse)
    );
    assert!(
        rel(&fine).abs() < rel(&coarse).abs(),
        "no convergence in dt"
    );
    assert!(matches!(explicit, Err(CellError::Unstable { .. })));
}
