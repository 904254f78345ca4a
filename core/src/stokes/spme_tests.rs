//! Checks of the smooth particle-mesh Ewald sum against the direct Hasimoto–Ewald reference
//! (docs/design.md "Sums"): error against the requested tolerance, convergence with grid refinement
//! at the B-spline order's rate, translation invariance, thread independence and typed errors.

use super::ewald::{DirectEwald, EwaldParams, Parallelism, PeriodicBox};
use super::spme::{Spme, SpmeParams};
use super::tests::{max_diff, max_norm, random_config};
use super::StokesError;
use crate::geometry::vec3::{add, Vec3};

const CUBE: Vec3 = [10.0, 10.0, 10.0];
const CHANNEL: Vec3 = [32.0, 9.0, 12.0];

/// A direct Ewald sum at 1e-13 with ξ = 1/a: the reference every SPME result is measured against
/// (its own error is ~1e-13 relative, see `tests::error_follows_requested_tolerance`).
fn reference(l: Vec3, x: &[Vec3], f: &[Vec3]) -> Vec<Vec3> {
    let bx = PeriodicBox::new(l).expect("box");
    let ew =
        DirectEwald::new(bx, EwaldParams::from_tolerance(1e-13, 1.0).expect("p")).expect("ewald");
    let mut u = vec![[0.0; 3]; x.len()];
    ew.apply(x, f, Parallelism::Sequential, &mut u)
        .expect("apply");
    u
}

fn spme(l: Vec3, params: SpmeParams, x: &[Vec3], f: &[Vec3], par: Parallelism) -> Vec<Vec3> {
    let sp = Spme::new(PeriodicBox::new(l).expect("box"), params).expect("spme");
    let mut u = vec![[0.0; 3]; x.len()];
    sp.apply(x, f, par, &mut u).expect("apply");
    u
}

/// SPME with [`SpmeParams::balanced`] meets the requested relative tolerance (max-norm error over
/// |u|max) against the direct sum, for 300 points in a 10³ cube and 400 in the 32 × 9 × 12 channel
/// box, with zero and nonzero net force, at 1e-3, 1e-4 and 1e-6.
#[test]
fn spme_matches_direct_ewald_to_tolerance() {
    for (l, n) in [(CUBE, 300), (CHANNEL, 400)] {
        let bx = PeriodicBox::new(l).expect("box");
        for zero_net in [true, false] {
            let (x, f) = random_config(n, l, zero_net, 11);
            let u_ref = reference(l, &x, &f);
            let s = max_norm(&u_ref);
            for tol in [1e-3, 1e-4, 1e-6] {
                let p = SpmeParams::balanced(tol, &bx, n).expect("params");
                let u = spme(l, p, &x, &f, Parallelism::Sequential);
                let err = max_diff(&u, &u_ref) / s;
                eprintln!(
                    "box {l:?}, N {n}, zero net {zero_net}, tol {tol:.0e}: ξ {:.3}, r_c {:.3}, \
                     grid {:?}, p {}: error {err:.3e} ({:.2} × tol)",
                    p.xi,
                    p.r_cut,
                    p.grid,
                    p.order,
                    err / tol
                );
                assert!(err <= tol, "tol {tol:e}: error {err:e}");
            }
        }
    }
}

/// Root-mean-square of |u − v| over the points.
fn rms_diff(u: &[Vec3], v: &[Vec3]) -> f64 {
    let sum: f64 = u
        .iter()
        .zip(v)
        .map(|(a, b)| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>())
        .sum();
    (sum / u.len() as f64).sqrt()
}

/// Grid refinement at fixed ξ = 0.5/a with the real-space part converged (r_c from 1e-14): the
/// Fourier error falls like h^p. ξ is small enough that the Gaussian truncation at the coarsest
/// grid's Nyquist wavenumber is below 1e-10, so the B-spline approximation is all that is measured.
#[test]
fn error_falls_at_the_spline_order_rate() {
    let l = CUBE;
    let (x, f) = random_config(100, l, true, 21);
    let u_ref = reference(l, &x, &f);
    let s = max_norm(&u_ref);
    let xi = 0.5;
    let r_cut = (-(1e-14f64).ln()).sqrt() / xi;
    for (order, grids) in [
        (4usize, &[12usize, 16, 24, 32, 48, 64, 96][..]),
        (6, &[12, 16, 20, 24, 32, 48]),
        (8, &[16, 20, 24, 32]),
    ] {
        let errs: Vec<f64> = grids
            .iter()
            .map(|&k| {
                let p = SpmeParams {
                    xi,
                    r_cut,
                    grid: [k; 3],
                    order,
                };
                rms_diff(&spme(l, p, &x, &f, Parallelism::Sequential), &u_ref) / s
            })
            .collect();
        // Least-squares slope of ln(error) against ln(K).
        let lk: Vec<f64> = grids.iter().map(|&k| (k as f64).ln()).collect();
        let le: Vec<f64> = errs.iter().map(|e| e.ln()).collect();
        let mk = lk.iter().sum::<f64>() / lk.len() as f64;
        let me = le.iter().sum::<f64>() / le.len() as f64;
        let slope = -lk
            .iter()
            .zip(&le)
            .map(|(a, b)| (a - mk) * (b - me))
            .sum::<f64>()
            / lk.iter().map(|a| (a - mk).powi(2)).sum::<f64>();
        eprintln!("p {order}: fitted rate {slope:.2}");
        assert!(
            slope > order as f64 - 0.25,
            "p {order}: fitted rate {slope}"
        );
        for i in 1..grids.len() {
            let rate = (errs[i - 1] / errs[i]).ln() / (grids[i] as f64 / grids[i - 1] as f64).ln();
            eprintln!(
                "p {order}: K {} → {}: error {:.3e} → {:.3e}, rate {rate:.2}",
                grids[i - 1],
                grids[i],
                errs[i - 1],
                errs[i]
            );
            assert!(rate > order as f64 - 1.0, "p {order}: local rate {rate}");
        }
    }
}

/// Shifting every point by the same vector leaves the periodic velocities unchanged; SPME breaks
/// this only through its grid. Both runs must meet the tolerance against the direct sum, so they
/// agree to 2·tol. Measured: differences 0.06–0.22 × tol, shifted runs 0.29–0.51 × tol from the
/// direct sum, at 1e-4 and 1e-6 in both boxes.
#[test]
fn translation_invariance() {
    for l in [CUBE, CHANNEL] {
        let bx = PeriodicBox::new(l).expect("box");
        let (x, f) = random_config(200, l, false, 31);
        let u_ref = reference(l, &x, &f);
        let s_ref = max_norm(&u_ref);
        for tol in [1e-4, 1e-6] {
            let p = SpmeParams::balanced(tol, &bx, x.len()).expect("params");
            let u = spme(l, p, &x, &f, Parallelism::Sequential);
            let s = max_norm(&u);
            for shift in [[0.37, -1.21, 2.9], [l[0] * 0.5, 0.123, -7.0 * l[2]]] {
                let xs: Vec<Vec3> = x.iter().map(|xi| add(*xi, shift)).collect();
                let us = spme(l, p, &xs, &f, Parallelism::Sequential);
                let d = max_diff(&u, &us) / s;
                let e = max_diff(&us, &u_ref) / s_ref;
                eprintln!(
                    "box {l:?}, tol {tol:.0e}, shift {shift:?}: difference {d:.3e}, \
                     shifted error vs direct {e:.3e}"
                );
                // Each run is within tol of the exact sum, so two runs are within 2·tol of each
                // other; the shifted run must also meet tol on its own.
                assert!(e <= tol, "shift {shift:?}: error {e:e}");
                assert!(d <= 2.0 * tol, "shift {shift:?}: difference {d:e}");
            }
        }
    }
}

/// Parallelism is a parameter (STYLE.md item 4): every thread count gives bitwise the serial result,
/// and the same typed error.
#[test]
fn threads_agree_with_sequential_bitwise() {
    let l = CHANNEL;
    let bx = PeriodicBox::new(l).expect("box");
    let (x, f) = random_config(500, l, false, 41);
    let p = SpmeParams::balanced(1e-6, &bx, x.len()).expect("params");
    let serial = spme(l, p, &x, &f, Parallelism::Sequential);
    for n in [1, 2, 3, 8] {
        let threads = Parallelism::Threads(std::num::NonZeroUsize::new(n).expect("nonzero"));
        assert_eq!(spme(l, p, &x, &f, threads), serial, "{n} threads");
    }
    let sp = Spme::new(bx, p).expect("spme");
    let mut bad = x.clone();
    bad[300] = add(bad[7], [0.0, 0.0, -l[2]]);
    let mut u = vec![[0.0; 3]; x.len()];
    let two = Parallelism::Threads(std::num::NonZeroUsize::new(2).expect("nonzero"));
    let e1 = sp.apply(&bad, &f, Parallelism::Sequential, &mut u);
    let e2 = sp.apply(&bad, &f, two, &mut u);
    assert!(
        matches!(
            e1,
            Err(StokesError::Coincident {
                target_index: 300,
                source_index: 7,
                ..
            })
        ),
        "{e1:?}"
    );
    assert_eq!(e1, e2);
}

/// Bad parameters and input from outside are typed errors.
#[test]
fn bad_input_is_a_typed_error() {
    let bx = PeriodicBox::new(CUBE).expect("box");
    for tol in [0.0, 1.0, f64::NAN] {
        assert!(matches!(
            SpmeParams::balanced(tol, &bx, 10),
            Err(StokesError::InvalidTolerance { .. })
        ));
    }
    for order in [0, 3, 5, 18] {
        assert!(matches!(
            SpmeParams::from_tolerance(1e-4, &bx, 1.0, order),
            Err(StokesError::InvalidSplineOrder { .. })
        ));
    }
    assert!(matches!(
        SpmeParams::from_tolerance(1e-4, &bx, f64::NAN, 6),
        Err(StokesError::InvalidParameter { name: "xi", .. })
    ));
    assert!(matches!(
        SpmeParams::from_tolerance(1e-4, &bx, 1e6, 6),
        Err(StokesError::TooExpensive { .. })
    ));
    let good = SpmeParams::from_tolerance(1e-4, &bx, 1.0, 6).expect("params");
    let coarse = SpmeParams {
        grid: [32, 10, 32],
        ..good
    };
    assert!(matches!(
        Spme::new(bx, coarse),
        Err(StokesError::InvalidGrid {
            axis: 1,
            size: 10,
            min: 12
        })
    ));
    let tiny_cut = SpmeParams {
        r_cut: 1e-4,
        ..good
    };
    assert!(matches!(
        Spme::new(bx, tiny_cut),
        Err(StokesError::TooExpensive { what: "cells", .. })
    ));
    let sp = Spme::new(bx, good).expect("spme");
    let x = [[0.5, 0.5, 0.5], [1.0, f64::INFINITY, 0.5]];
    let f = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]];
    let mut u = [[0.0; 3]; 2];
    assert!(matches!(
        sp.apply(&x, &f, Parallelism::Sequential, &mut u),
        Err(StokesError::NonFinite {
            what: "point",
            index: 1
        })
    ));
}
