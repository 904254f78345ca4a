//! Checks of the direct Hasimoto–Ewald sum (docs/references.md "Periodic Stokeslet (Hasimoto
//! split)"): ξ-independence, a brute-force lattice sum, symmetries, the zero cell mean, the self
//! term, and the error against the requested tolerance.
// Tensor components are clearest as indices (G_ij, G_ji).
#![allow(clippy::needless_range_loop)]

use std::f64::consts::PI;

use super::ewald::{
    hasimoto_real_apply, hasimoto_real_block, DirectEwald, EwaldParams, Parallelism, PeriodicBox,
};
use super::kernels::stokeslet_apply;
use super::StokesError;
use crate::geometry::vec3::{add, norm, scale, sub, Vec3};

/// Deterministic uniform numbers in [0, 1) (xorshift64*), so the tests need no dependency.
pub(super) struct Rng(u64);

impl Rng {
    pub(super) fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub(super) fn point(&mut self, l: Vec3) -> Vec3 {
        [self.next() * l[0], self.next() * l[1], self.next() * l[2]]
    }
    pub(super) fn force(&mut self) -> Vec3 {
        [self.next() - 0.5, self.next() - 0.5, self.next() - 0.5]
    }
}

/// `n` random points in the box with random forces; the mean force is removed when `zero_net`.
pub(super) fn random_config(
    n: usize,
    l: Vec3,
    zero_net: bool,
    seed: u64,
) -> (Vec<Vec3>, Vec<Vec3>) {
    let mut rng = Rng(seed);
    let x: Vec<Vec3> = (0..n).map(|_| rng.point(l)).collect();
    let mut f: Vec<Vec3> = (0..n).map(|_| rng.force()).collect();
    if zero_net {
        let mean = scale(1.0 / n as f64, f.iter().fold([0.0; 3], |a, &b| add(a, b)));
        for fi in &mut f {
            *fi = sub(*fi, mean);
        }
    }
    (x, f)
}

pub(super) fn max_norm(u: &[Vec3]) -> f64 {
    u.iter().map(|v| norm(*v)).fold(0.0, f64::max)
}

pub(super) fn max_diff(u: &[Vec3], v: &[Vec3]) -> f64 {
    u.iter()
        .zip(v)
        .map(|(a, b)| norm(sub(*a, *b)))
        .fold(0.0, f64::max)
}

fn apply(l: Vec3, params: EwaldParams, x: &[Vec3], f: &[Vec3]) -> Vec<Vec3> {
    let ew = DirectEwald::new(PeriodicBox::new(l).expect("box"), params).expect("ewald");
    let mut u = vec![[0.0; 3]; x.len()];
    ew.apply(x, f, Parallelism::Sequential, &mut u)
        .expect("apply");
    u
}

const BOX: Vec3 = [3.0, 2.0, 1.5];

/// (a) The split sum does not depend on ξ (docs/references.md "Periodic Stokeslet (Hasimoto
/// split)": three ξ agree to 1e-9 in a non-cubic box with zero net force). Tolerance 1e-15 for
/// each, ξ = 2, 3.5, 5 /a; bound: max relative difference 1e-9. The same holds with a net force:
/// the Hasimoto real-space kernel has zero volume integral (see
/// `hasimoto_real_kernel_has_zero_mean`), so the k = 0 term it would carry vanishes for every ξ;
/// zero net force is sufficient for ξ-independence, not necessary.
#[test]
fn result_is_independent_of_xi() {
    for zero_net in [true, false] {
        let (x, f) = random_config(20, BOX, zero_net, 7);
        let runs: Vec<Vec<Vec3>> = [2.0, 3.5, 5.0]
            .iter()
            .map(|&xi| {
                apply(
                    BOX,
                    EwaldParams::from_tolerance(1e-15, xi).expect("p"),
                    &x,
                    &f,
                )
            })
            .collect();
        let scale_u = max_norm(&runs[0]);
        let d1 = max_diff(&runs[0], &runs[1]) / scale_u;
        let d2 = max_diff(&runs[0], &runs[2]) / scale_u;
        eprintln!("zero net force {zero_net}: ξ 2 vs 3.5: {d1:.3e}, 2 vs 5: {d2:.3e} (|u|max {scale_u:.3e})");
        assert!(d1 < 1e-9 && d2 < 1e-9);
    }
}

/// An "octupole" cluster: forces ±f at the eight corners x0 + {0, a} + {0, b} + {0, c}, with sign
/// (−1)^(i+j+k). Its net force, force dipole Σ f x and second moment Σ f x x all vanish, so its far
/// field is ∇∇∇S·(…) ~ 1/r⁴.
fn octupole(x0: Vec3, a: Vec3, b: Vec3, c: Vec3, f: Vec3) -> Vec<(Vec3, Vec3)> {
    let mut out = Vec::new();
    for i in 0..2 {
        for j in 0..2 {
            for k in 0..2 {
                let x = add(
                    add(x0, scale(i as f64, a)),
                    add(scale(j as f64, b), scale(k as f64, c)),
                );
                let s = if (i + j + k) % 2 == 0 { 1.0 } else { -1.0 };
                out.push((x, scale(s, f)));
            }
        }
    }
    out
}

/// Brute-force lattice sum (1/8π) Σ_{|n·L| ≤ radius} Σ_s S(x_t − x_s − n·L) f_s, skipping r = 0.
fn brute_lattice(l: Vec3, x: &[Vec3], f: &[Vec3], radius: f64) -> Vec<Vec3> {
    let m = l.map(|li| (radius / li).ceil() as i64);
    let mut shifts = Vec::new();
    for i in -m[0]..=m[0] {
        for j in -m[1]..=m[1] {
            for k in -m[2]..=m[2] {
                let v = [i as f64 * l[0], j as f64 * l[1], k as f64 * l[2]];
                if norm(v) <= radius {
                    shifts.push(v);
                }
            }
        }
    }
    x.iter()
        .map(|xt| {
            let mut u = [0.0; 3];
            for v in &shifts {
                for (xs, fs) in x.iter().zip(f) {
                    let r = sub(sub(*xt, *xs), *v);
                    if norm(r) > 0.0 {
                        u = add(u, stokeslet_apply(r, *fs));
                    }
                }
            }
            scale(1.0 / (8.0 * PI), u)
        })
        .collect()
}

/// (b) Against a brute-force lattice sum. For point forces with zero net force the image sum of
/// Stokeslets converges only conditionally: the force dipole of the cell gives a shape-dependent
/// uniform velocity gradient and its second moment a shape-dependent uniform velocity. The check
/// therefore uses a cell made of octupole clusters (see [`octupole`]), whose net force, dipole and
/// second moment all vanish: each cell's far field decays like 1/r⁴, the lattice sum converges
/// absolutely to a unique periodic field, and that field has no k = 0 component (the cluster's
/// Fourier transform vanishes like k³ while Ŝ grows like 1/k²), so it must equal the Hasimoto sum
/// exactly, with no mean flow to remove. Truncating at a sphere of radius R drops a 1/r⁴ tail whose
/// leading (odd, ∇³S) part cancels over spherical shells, leaving O(R⁻²): the test asks the error to
/// fall at least fourfold per doubling of R (8, 16, 32 times Ly) and to end below 1e-6 of |u|max.
#[test]
fn matches_brute_force_lattice_sum() {
    let l = [1.0, 1.3, 0.8];
    let mut pts = octupole(
        [0.1, 0.2, 0.1],
        [0.3, 0.05, 0.0],
        [0.0, 0.35, 0.1],
        [0.05, 0.0, 0.25],
        [1.0, -0.5, 0.3],
    );
    pts.extend(octupole(
        [0.55, 0.7, 0.35],
        [0.2, 0.0, 0.05],
        [0.1, 0.3, 0.0],
        [0.0, 0.05, 0.3],
        [-0.2, 0.4, 0.9],
    ));
    let x: Vec<Vec3> = pts.iter().map(|p| p.0).collect();
    let f: Vec<Vec3> = pts.iter().map(|p| p.1).collect();
    let ewald = apply(
        l,
        EwaldParams::balanced(1e-14, &PeriodicBox::new(l).expect("box"), x.len()).expect("p"),
        &x,
        &f,
    );
    let s = max_norm(&ewald);
    let mut prev = f64::INFINITY;
    for lengths in [8.0, 16.0, 32.0] {
        let radius = lengths * 1.3;
        let brute = brute_lattice(l, &x, &f, radius);
        let err = max_diff(&brute, &ewald) / s;
        eprintln!("lattice sum to R = {radius:.1}: relative error {err:.3e}");
        assert!(err < prev / 4.0);
        prev = err;
    }
    assert!(prev < 1e-6);
}

/// The periodic Green's function column G(d)·e_j: velocity at d from a unit force at the origin.
fn green(ew: &DirectEwald, d: Vec3, f: Vec3) -> Vec3 {
    let mut u = [[0.0; 3]];
    ew.evaluate(&[[0.0; 3]], &[f], &[d], Parallelism::Sequential, &mut u)
        .expect("evaluate");
    u[0]
}

/// (c) Symmetries of the periodic Green's function: G(d) is a symmetric matrix, even in d,
/// periodic in every box vector, invariant under translating source and target together, and
/// reflecting one axis of an orthorhombic box maps G to R·G·R. Bound: 1e-12 of |G| (rounding of the
/// sums at tolerance 1e-14); 1e-10 for a target 1000 boxes away, whose coordinates carry ~5e-13 of
/// rounding.
#[test]
fn periodic_green_function_symmetries() {
    let bx = PeriodicBox::new(BOX).expect("box");
    let ew = DirectEwald::new(bx, EwaldParams::balanced(1e-14, &bx, 2).expect("p")).expect("ewald");
    let d = [0.7, -0.45, 0.3];
    let e = |j: usize| {
        let mut v = [0.0; 3];
        v[j] = 1.0;
        v
    };
    let g: Vec<Vec3> = (0..3).map(|j| green(&ew, d, e(j))).collect();
    let gmax = g.iter().map(|c| norm(*c)).fold(0.0, f64::max);
    let tol = 1e-12 * gmax;
    let mut worst: f64 = 0.0;
    let mut far_worst: f64 = 0.0;
    for j in 0..3 {
        for i in 0..3 {
            worst = worst.max((g[j][i] - g[i][j]).abs());
        }
        let minus = green(&ew, scale(-1.0, d), e(j));
        worst = worst.max(norm(sub(minus, g[j])));
        let shifted = green(&ew, add(d, [BOX[0], -2.0 * BOX[1], BOX[2]]), e(j));
        worst = worst.max(norm(sub(shifted, g[j])));
        // Far images: a target 1000 boxes away (rounding of the coordinate itself is ~1e-13).
        let far = green(&ew, add(d, [1000.0 * BOX[0], 0.0, -1000.0 * BOX[2]]), e(j));
        far_worst = far_worst.max(norm(sub(far, g[j])));
        // Translate source and target together (across the box boundary).
        let t = [2.9, 1.7, -0.4];
        let mut u = [[0.0; 3]];
        ew.evaluate(&[t], &[e(j)], &[add(t, d)], Parallelism::Sequential, &mut u)
            .expect("evaluate");
        worst = worst.max(norm(sub(u[0], g[j])));
        // Reflect x: G(Rd) = R G(d) R with R = diag(−1, 1, 1).
        let rd = [-d[0], d[1], d[2]];
        let sign = |i: usize| if i == 0 { -1.0 } else { 1.0 };
        let gr = green(&ew, rd, e(j));
        for i in 0..3 {
            worst = worst.max((gr[i] - sign(i) * sign(j) * g[j][i]).abs());
        }
    }
    eprintln!(
        "Green's function symmetries: worst deviation {worst:.3e}, 1000 boxes away {far_worst:.3e} (|G| {gmax:.3e})"
    );
    assert!(worst < tol);
    // 1000 boxes shift coordinates by ~3e3, whose rounding (~5e-13) moves G by |∇G|·5e-13.
    assert!(far_worst < 1e-10 * gmax);
}

/// The real-space Stokeslet's matrix is its action on the unit vectors, column by column.
#[test]
fn hasimoto_real_block_is_the_applied_kernel() {
    for (r, xi) in [
        ([0.3, -1.2, 0.7], 0.35),
        ([2.0, 0.1, -0.4], 0.8),
        ([0.05, 0.0, 0.02], 2.0),
    ] {
        let block = hasimoto_real_block(r, xi);
        for c in 0..3 {
            let mut e = [0.0; 3];
            e[c] = 1.0;
            let u = hasimoto_real_apply(r, xi, e);
            for row in 0..3 {
                assert!((block[row][c] - u[row]).abs() <= 1e-14 * u[row].abs().max(1e-3));
            }
        }
    }
}

/// The Hasimoto real-space kernel has zero volume integral, ∫ S_R dV = 4π∫₀^∞ r(A + B/3) dr · I = 0
/// with A = erfc(ξr) − g, B = erfc(ξr) + g, g = (2ξr/√π)e^{−ξ²r²}: analytically 4π[1/(3ξ²) − 1/(3ξ²)].
/// So the real-space sum adds nothing to the cell mean and the cell-mean velocity is exactly the
/// (excluded) k = 0 term: zero. Checked by composite Simpson quadrature of the trace on [0, 12/ξ];
/// bound 1e-10 of the separate magnitudes 4π/(3ξ²).
#[test]
fn hasimoto_real_kernel_has_zero_mean() {
    for xi in [0.5, 2.0, 7.0] {
        let n = 20_000;
        let h = 12.0 / xi / n as f64;
        let integrand = |r: f64| {
            if r == 0.0 {
                return 0.0;
            }
            // Trace of S_R at r·e_x over 3: (A + B/3)/r, times 4πr².
            let tr: f64 = (0..3)
                .map(|j| {
                    let mut fj = [0.0; 3];
                    fj[j] = 1.0;
                    hasimoto_real_apply([r, 0.0, 0.0], xi, fj)[j]
                })
                .sum();
            4.0 * PI * r * r * tr / 3.0
        };
        let mut sum = integrand(0.0) + integrand(12.0 / xi);
        for i in 1..n {
            sum += integrand(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        let integral = sum * h / 3.0;
        let magnitude = 4.0 * PI / (3.0 * xi * xi);
        eprintln!(
            "ξ = {xi}: ∫ S_R dV / (4π/3ξ²) = {:.3e}",
            integral / magnitude
        );
        assert!(integral.abs() < 1e-10 * magnitude);
    }
}

/// (c) The periodic velocity field has zero cell mean, measured on the assembled field: the average of
/// u over a cell-centred n³ grid. With 1/r singularities at the forces, the grid average differs from
/// the true mean by the aliased Fourier coefficients at multiples of n·2π/L, which fall like 1/n² when
/// the forces sit at the same place relative to the grid at every n (here: on grid-cell corners, at
/// multiples of L/4). The mean is measured against the fixed scale |F_net|/(8π V^{1/3}) (not |u|max,
/// which grows like n as grid points approach the forces). Bound: the grid mean falls at a rate within
/// 0.3 of 2 from n = 8 to 16 to 32.
#[test]
fn velocity_field_has_zero_cell_mean() {
    let l = BOX;
    let bx = PeriodicBox::new(l).expect("box");
    let sources = [[0.75, 0.5, 0.375], [2.25, 1.0, 1.125], [1.5, 1.5, 0.75]];
    let forces = [[1.0, 0.3, -0.2], [-0.4, 0.8, 0.5], [0.1, -0.6, 0.9]];
    let ew = DirectEwald::new(bx, EwaldParams::balanced(1e-10, &bx, 3).expect("p")).expect("ewald");
    let mut means = Vec::new();
    for n in [8usize, 16, 32] {
        let mut targets = Vec::with_capacity(n * n * n);
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    targets.push([
                        (i as f64 + 0.5) * l[0] / n as f64,
                        (j as f64 + 0.5) * l[1] / n as f64,
                        (k as f64 + 0.5) * l[2] / n as f64,
                    ]);
                }
            }
        }
        let mut u = vec![[0.0; 3]; targets.len()];
        ew.evaluate(&sources, &forces, &targets, Parallelism::Sequential, &mut u)
            .expect("evaluate");
        let mean = scale(
            1.0 / u.len() as f64,
            u.iter().fold([0.0; 3], |a, &b| add(a, b)),
        );
        let f_net = forces.iter().fold([0.0; 3], |a, &b| add(a, b));
        let rel = norm(mean) / (norm(f_net) / (8.0 * PI * bx.volume().cbrt()));
        means.push(rel);
        eprintln!(
            "grid n = {n}: |mean u| / (|F|/8πV^(1/3)) = {rel:.3e}, |u|max {:.3e}",
            max_norm(&u)
        );
    }
    for w in means.windows(2) {
        let rate = (w[0] / w[1]).log2();
        eprintln!("zero-mean rate {rate:.3}");
        assert!((rate - 2.0).abs() < 0.3);
    }
}

/// The self term: the velocity at a forcing point equals the limit of the field next to it minus the
/// point's own free-space Stokeslet, u(x_m) = lim_{ε→0} [u(x_m + ε) − S(ε)·f_m/8π]. The remainder
/// is smooth, so the difference is O(ε): bound 10·ε·|u|max at ε = 1e-5 (measured value printed).
#[test]
fn self_term_is_the_regular_part_at_the_point() {
    let (x, f) = random_config(6, BOX, true, 11);
    let bx = PeriodicBox::new(BOX).expect("box");
    let ew = DirectEwald::new(bx, EwaldParams::balanced(1e-14, &bx, 6).expect("p")).expect("ewald");
    let mut u = vec![[0.0; 3]; x.len()];
    ew.apply(&x, &f, Parallelism::Sequential, &mut u)
        .expect("apply");
    let eps = [1e-5, -0.6e-5, 0.3e-5];
    let targets: Vec<Vec3> = x.iter().map(|&xi| add(xi, eps)).collect();
    let mut v = vec![[0.0; 3]; x.len()];
    ew.evaluate(&x, &f, &targets, Parallelism::Sequential, &mut v)
        .expect("evaluate");
    let mut worst: f64 = 0.0;
    for m in 0..x.len() {
        let own = scale(1.0 / (8.0 * PI), stokeslet_apply(eps, f[m]));
        worst = worst.max(norm(sub(sub(v[m], own), u[m])));
    }
    let s = max_norm(&u);
    eprintln!("self term: |u(x+ε) − S(ε)f/8π − u(x)| = {worst:.3e} (|u|max {s:.3e})");
    assert!(worst < 10.0 * norm(eps) * s);
}

/// (d) The error against the requested tolerance: for tolerances 1e-2 … 1e-12 (balanced ξ), the
/// max-norm velocity error relative to |u|max, against a 1e-15 run with a 1.3× larger ξ, in two
/// configurations: 40 points in the small 3 × 2 × 1.5 box and 100 points in the channel box
/// 32 × 9 × 12. The estimates e^{−ξ²r_c²} = e^{−k_max²/4ξ²} = tol are the exponential factors of the
/// truncation errors only (docs/references.md writes "error ≈"); the algebraic prefactor depends on
/// the configuration (the absolute error scales with ξ|f|, |u|max with |f|/d for the closest pair
/// distance d). Measured error/tol: small box 1.06, 1.53, 1.50, 1.52, 2.01, 1.44; channel box 0.08,
/// 0.10, 0.11, 0.15, 0.11, 0.11. So a request is met to within a factor 2, not strictly, and can be
/// ten times pessimistic in a dilute box. The test asserts error ≤ 3·tol at every tolerance.
#[test]
fn error_follows_requested_tolerance() {
    for (l, n) in [(BOX, 40), ([32.0, 9.0, 12.0], 100)] {
        let (x, f) = random_config(n, l, true, 3);
        let bx = PeriodicBox::new(l).expect("box");
        let reference = {
            let p = EwaldParams::balanced(1e-15, &bx, x.len()).expect("p");
            apply(
                l,
                EwaldParams::from_tolerance(1e-15, 1.3 * p.xi).expect("p"),
                &x,
                &f,
            )
        };
        let s = max_norm(&reference);
        for tol in [1e-2, 1e-4, 1e-6, 1e-8, 1e-10, 1e-12] {
            let p = EwaldParams::balanced(tol, &bx, x.len()).expect("p");
            let err = max_diff(&apply(l, p, &x, &f), &reference) / s;
            eprintln!(
                "box {l:?}, N {n}, tol {tol:.0e}: ξ {:.3}, r_c {:.3}, k_max {:.2}: relative error {err:.3e} ({:.2} × tol)",
                p.xi,
                p.r_cut,
                p.k_max,
                err / tol
            );
            assert!(err <= 3.0 * tol, "tol {tol:e}: error {err:e}");
        }
    }
}

/// Bad input from outside is a typed error, never a panic or a NaN.
#[test]
fn bad_input_is_a_typed_error() {
    assert!(matches!(
        PeriodicBox::new([1.0, 0.0, 1.0]),
        Err(StokesError::InvalidBox { axis: 1, .. })
    ));
    assert!(matches!(
        PeriodicBox::new([1.0, 1.0, f64::NAN]),
        Err(StokesError::InvalidBox { axis: 2, .. })
    ));
    for tol in [0.0, 1.0, -1e-3, f64::NAN] {
        assert!(matches!(
            EwaldParams::from_tolerance(tol, 1.0),
            Err(StokesError::InvalidTolerance { .. })
        ));
    }
    assert!(matches!(
        EwaldParams::from_tolerance(1e-6, -1.0),
        Err(StokesError::InvalidParameter { name: "xi", .. })
    ));
    let bx = PeriodicBox::new(BOX).expect("box");
    let huge = EwaldParams {
        xi: 1.0,
        r_cut: 1.0,
        k_max: 1e4,
    };
    assert!(matches!(
        DirectEwald::new(bx, huge),
        Err(StokesError::TooExpensive { .. })
    ));
    // Absurd cutoffs are an error, not an integer overflow.
    for (r_cut, k_max) in [(1e300, 1.0), (1.0, 1e300), (f64::MAX, f64::MAX)] {
        let p = EwaldParams {
            xi: 1.0,
            r_cut,
            k_max,
        };
        assert!(matches!(
            DirectEwald::new(bx, p),
            Err(StokesError::TooExpensive { .. })
        ));
    }
    let ew = DirectEwald::new(bx, EwaldParams::balanced(1e-6, &bx, 2).expect("p")).expect("ewald");
    let mut u = vec![[0.0; 3]; 2];
    // The second point is the first shifted by a box vector: coincident modulo the box.
    let x = [[0.5, 0.5, 0.5], [0.5 + BOX[0], 0.5, 0.5]];
    let f = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]];
    assert!(matches!(
        ew.apply(&x, &f, Parallelism::Sequential, &mut u),
        Err(StokesError::Coincident { .. })
    ));
    let x = [[0.5, 0.5, 0.5], [1.0, f64::INFINITY, 0.5]];
    assert!(matches!(
        ew.apply(&x, &f, Parallelism::Sequential, &mut u),
        Err(StokesError::NonFinite {
            what: "point",
            index: 1
        })
    ));
}

/// Parallelism is a parameter (STYLE.md item 4): sequential and threaded sums agree bitwise, for
/// `apply` and `evaluate`, and the threaded sum reports the same typed error.
#[test]
fn threads_agree_with_sequential_bitwise() {
    let (x, f) = random_config(37, BOX, true, 5);
    let bx = PeriodicBox::new(BOX).expect("box");
    let ew = DirectEwald::new(bx, EwaldParams::balanced(1e-10, &bx, x.len()).expect("p"))
        .expect("ewald");
    let targets: Vec<Vec3> = random_config(23, BOX, false, 9).0;
    let run = |par: Parallelism| {
        let mut u = vec![[0.0; 3]; x.len()];
        ew.apply(&x, &f, par, &mut u).expect("apply");
        let mut v = vec![[0.0; 3]; targets.len()];
        ew.evaluate(&x, &f, &targets, par, &mut v)
            .expect("evaluate");
        (u, v)
    };
    let serial = run(Parallelism::Sequential);
    for n in [1, 2, 3, 8] {
        let threads = Parallelism::Threads(std::num::NonZeroUsize::new(n).expect("nonzero"));
        assert_eq!(run(threads), serial, "{n} threads");
    }
    let mut bad = x.clone();
    bad[30] = add(bad[4], [0.0, BOX[1], 0.0]);
    let mut u = vec![[0.0; 3]; x.len()];
    let two = Parallelism::Threads(std::num::NonZeroUsize::new(2).expect("nonzero"));
    let e1 = ew.apply(&bad, &f, Parallelism::Sequential, &mut u);
    let e2 = ew.apply(&bad, &f, two, &mut u);
    assert!(matches!(e1, Err(StokesError::Coincident { .. })));
    assert_eq!(e1, e2);
}

/// The wave sums to and from a plane of points by FFT are the direct sums over the same points:
/// general singularities (forces, stresslets, torques) onto a plane at z = 0 and at z = 1.3, and
/// the plane's point forces onto scattered targets.
#[test]
fn plane_wave_sums_by_fft_are_the_direct_sums() {
    use super::ewald::{PlaneGrid, Singularity};
    let l = [6.0, 4.5, 5.0];
    let bx = PeriodicBox::new(l).expect("box");
    let ew =
        DirectEwald::new(bx, EwaldParams::balanced(1e-10, &bx, 40).expect("p")).expect("ewald");
    let sources: Vec<Vec3> = (0..7)
        .map(|k| {
            let t = k as f64;
            [
                (1.7 * t + 0.3) % 6.0,
                (0.9 * t + 1.1) % 4.5,
                0.4 + (0.6 * t) % 4.0,
            ]
        })
        .collect();
    let strengths: Vec<Singularity> = (0..7)
        .map(|k| {
            let t = k as f64;
            Singularity {
                force: [t.sin(), (2.0 * t).cos(), 0.5 - 0.1 * t],
                stresslet: std::array::from_fn(|r| {
                    std::array::from_fn(|c| ((r * 3 + c) as f64 + t).sin())
                }),
                torque: [0.2 * t, -(t.cos()), 0.3],
            }
        })
        .collect();
    let worst = |a: &[Vec3], b: &[Vec3]| {
        let scale = b.iter().map(|v| norm(*v)).fold(0.0, f64::max);
        let err = a
            .iter()
            .zip(b)
            .map(|(x, y)| norm(sub(*x, *y)))
            .fold(0.0, f64::max);
        err / scale
    };
    for z in [0.0, 1.3] {
        let plane = PlaneGrid::new(12, 9, [0.5, 0.5], z);
        let points = plane.points();
        let by_fft = ew
            .fourier_part_on_plane(&sources, &strengths, &plane, Parallelism::Sequential)
            .expect("plane sum");
        let mut direct = vec![[0.0; 3]; points.len()];
        ew.fourier_part(
            &sources,
            &strengths,
            &points,
            Parallelism::Sequential,
            &mut direct,
        )
        .expect("direct sum");
        let e = worst(&by_fft, &direct);
        assert!(e < 1e-12, "onto the plane at z = {z}: {e:e}");

        let forces: Vec<Vec3> = (0..points.len())
            .map(|m| {
                let t = m as f64;
                [(0.37 * t).sin(), (0.11 * t).cos(), (0.05 * t).sin() - 0.2]
            })
            .collect();
        let as_points: Vec<Singularity> = forces
            .iter()
            .map(|f| Singularity {
                force: *f,
                ..Default::default()
            })
            .collect();
        let mut by_fft = vec![[0.0; 3]; sources.len()];
        ew.fourier_part_from_plane(
            &plane,
            &forces,
            &sources,
            Parallelism::Sequential,
            &mut by_fft,
        )
        .expect("plane sum");
        let mut direct = vec![[0.0; 3]; sources.len()];
        ew.fourier_part(
            &points,
            &as_points,
            &sources,
            Parallelism::Sequential,
            &mut direct,
        )
        .expect("direct sum");
        let e = worst(&by_fft, &direct);
        assert!(e < 1e-12, "from the plane at z = {z}: {e:e}");
    }
    // A plane that does not tile the box is refused.
    let wrong = PlaneGrid::new(10, 9, [0.5, 0.5], 0.0);
    assert!(matches!(
        ew.fourier_part_on_plane(&sources, &strengths, &wrong, Parallelism::Sequential),
        Err(StokesError::Plane(_))
    ));
}
