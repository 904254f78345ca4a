//! The capsule in shear against small-deformation theory, and the run's typed failures.

use std::f64::consts::FRAC_PI_4;

use super::capsule::{small_deformation_d, CapsuleError, CapsuleShear, DEFAULT_CFL};
use crate::membrane::Law;

fn run(
    law: Law,
    ca: f64,
    level: u32,
    strain: f64,
    cfl: f64,
) -> Result<super::capsule::CapsuleReport, CapsuleError> {
    CapsuleShear {
        law,
        ca,
        level,
        strain,
        cfl,
    }
    .run()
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
        CapsuleError::Unstable { step, ratio, .. } => {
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
            Err(CapsuleError::Input { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    match run(Law::Skalak { gs: 1.0, c: -1.0 }, 0.1, 2, 1.0, 2.0) {
        Err(CapsuleError::Input { field, .. }) => assert_eq!(field, "c"),
        other => panic!("{other:?}"),
    }
}
