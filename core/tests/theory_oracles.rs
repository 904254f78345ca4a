//! The theory solver against the oracles of docs/references.md ("Theory-solver oracles"): the local
//! limit of the collision flux, the semi-infinite simple-shear profile, the trace-species
//! quadrature, and the P1 convergence rate on smooth data.

use hemoflux_core::theory::channel::Channel;
use hemoflux_core::theory::collision::PairKernel;
use hemoflux_core::theory::input::{LiftLaw, Tables};
use hemoflux_core::theory::mesh::Mesh;
use hemoflux_core::theory::table::{Interpolator, Role};
use hemoflux_core::theory::{
    synthetic, DeltaTable, FlowKind, Kappa, PreparedTheory, RbcSolution, TheoryInput, Trace,
    CELL_VOLUME,
};

/// A z-independent Gaussian table, the same for both roles: Δ = amp · exp(−(δz/σ)² − (δy/σ)²) with
/// σ = 0.4 R on axes reaching the cutoff R.
fn gaussian_table(amp: f64, r: f64) -> DeltaTable {
    let sigma = 0.4 * r;
    let ax: Vec<f64> = (0..=24).map(|k| r * k as f64 / 24.0).collect();
    DeltaTable::from_fn(vec![0.0, 1000.0], ax.clone(), ax, |_, dy, dz| {
        let v = amp * (-(dz / sigma).powi(2) - (dy / sigma).powi(2)).exp();
        (v, v)
    })
}

/// K1 = ½∫∫Δ²|δz| and K2 = ∫∫Δ δz|δz| over all δz, δy (docs/references.md "Theory-solver
/// oracles"), by a fine midpoint rule over the interpolated table, Δ being odd in δz and even in
/// δy.
fn moments(table: &Interpolator, r: f64) -> (f64, f64) {
    let n = 600;
    let d = r / n as f64;
    let (mut k1, mut k2) = (0.0, 0.0);
    for i in 0..n {
        let dz = (i as f64 + 0.5) * d;
        for j in 0..n {
            let dy = (j as f64 + 0.5) * d;
            let delta = table.delta(Role::NearCenter, 10.0, dy, dz);
            k1 += 0.5 * 4.0 * delta * delta * dz * d * d;
            k2 += 4.0 * delta * dz * dz * d * d;
        }
    }
    (k1, k2)
}

/// Simple shear between walls 40 a apart, no nonlocal correction.
fn shear_input(table: DeltaTable, r: f64, step: f64) -> TheoryInput {
    let mut input = synthetic::input(40.0, FlowKind::Shear, None);
    input.kappa = Some(Kappa::Value(0.0));
    input.tables = Tables {
        cc: table,
        cp: None,
        pp: None,
    };
    input.cutoff = r;
    input.integration_step = step;
    input
}

/// Oracle: as Δ and its range shrink, the nonlocal flux tends to F = −K1(γ̇n²)′ − K2 γ̇ n n′.
#[test]
fn nonlocal_flux_converges_to_its_local_limit() {
    let n = |z: f64| 0.2 + 0.1 * (z / 3.0).sin();
    let dn = |z: f64| 0.1 / 3.0 * (z / 3.0).cos();
    let mut errors = Vec::new();
    for &s in &[0.4, 0.2, 0.1] {
        let r = 3.0 * s;
        let input = shear_input(gaussian_table(0.3 * s, r), r, 0.05 * s);
        let channel = Channel::new(&input);
        let table = Interpolator::new(&input.tables.cc, r);
        let (k1, k2) = moments(&table, r);
        let kernel = PairKernel {
            channel: &channel,
            table: &table,
            step: 0.05 * s,
        };
        let z = 20.0;
        let f = kernel.flux(z, 0.0625 * s, n, n, 1.0);
        let local = -(2.0 * k1 + k2) * n(z) * dn(z);
        let err = (f / local - 1.0).abs();
        eprintln!("local limit: s = {s}: F = {f:.6e}, local {local:.6e}, relative error {err:.3e}");
        errors.push(err);
    }
    assert!(errors[2] < 0.01, "{errors:?}");
    // The error falls with the scale s: the leading corrections are O(δz²) relative (the O(Δ)
    // terms cancel between the two crossing directions for symmetric Δ), so about second order.
    let rate = (errors[1] / errors[2]).log2();
    assert!(
        errors[0] > errors[1] && errors[1] > errors[2] && rate > 1.5,
        "errors {errors:?}, rate {rate}"
    );
}

/// Oracle: the same limit in Poiseuille flow, where γ̇ varies: F → −K1(γ̇n²)′ − K2 γ̇ n n′.
#[test]
fn nonlocal_flux_converges_to_its_local_limit_in_poiseuille_flow() {
    let n = |z: f64| 0.2 + 0.1 * (z / 3.0).sin();
    let dn = |z: f64| 0.1 / 3.0 * (z / 3.0).cos();
    let mut errors = Vec::new();
    for &s in &[0.4, 0.2, 0.1] {
        let r = 3.0 * s;
        let mut input = synthetic::input(12.0, FlowKind::Poiseuille, None);
        input.tables = Tables {
            cc: gaussian_table(0.3 * s, r),
            cp: None,
            pp: None,
        };
        input.cutoff = r;
        let channel = Channel::new(&input);
        let table = Interpolator::new(&input.tables.cc, r);
        let (k1, k2) = moments(&table, r);
        let kernel = PairKernel {
            channel: &channel,
            table: &table,
            step: 0.05 * s,
        };
        let z = 3.0;
        let g = channel.gamma(z);
        let dg = -2.0 / 12.0;
        let f = kernel.flux(z, 0.0625 * s, n, n, 1.0);
        let local = -k1 * (dg * n(z) * n(z) + 2.0 * g * n(z) * dn(z)) - k2 * g * n(z) * dn(z);
        let err = (f / local - 1.0).abs();
        eprintln!("local limit, Poiseuille: s = {s}: F = {f:.6e}, local {local:.6e}, relative error {err:.3e}");
        errors.push(err);
    }
    let rate = (errors[1] / errors[2]).log2();
    assert!(
        errors[2] < 0.01 && errors[0] > errors[1] && errors[1] > errors[2] && rate > 0.8,
        "errors {errors:?}, rate {rate}"
    );
}

/// The local-limit profile in wall-bounded shear with the two walls' lifts: φ′ = u/K where φ > 0, with
/// φ = 0 below the front l fixed by the hematocrit.
fn local_shear_profile(xi: f64, alpha: f64, lz: f64, k: f64, l: f64, z: f64) -> f64 {
    if z <= l {
        return 0.0;
    }
    let g = |y: f64| (y.powf(1.0 - alpha) + (lz - y).powf(1.0 - alpha)) / (1.0 - alpha);
    xi / k * (g(z) - g(l))
}

fn local_shear_mass(xi: f64, alpha: f64, lz: f64, k: f64, l: f64) -> f64 {
    let half = 0.5 * lz;
    let n = 4000;
    let h = (half - l) / n as f64;
    (0..n)
        .map(|i| local_shear_profile(xi, alpha, lz, k, l, l + (i as f64 + 0.5) * h) * h)
        .sum::<f64>()
        / half
}

/// Oracle: the semi-infinite (here: wide, 40 a) simple-shear channel, self species, D̄ = 0, once Δ ≪ l.
#[test]
fn wall_bounded_shear_profile_matches_the_local_solution() {
    let (s, alpha, ht, l_target) = (0.1, 1.3, 0.1, 3.0);
    let r = 3.0 * s;
    let table = gaussian_table(0.3 * s, r);
    let (k1, k2) = moments(&Interpolator::new(&table, r), r);
    let k = (2.0 * k1 + k2) / CELL_VOLUME;
    let mut input = shear_input(table, r, 0.05 * s);
    // ξ such that the local solution's front sits at l = 3 a at Ht = 0.1.
    let xi = ht / local_shear_mass(1.0, alpha, 40.0, k, l_target);
    input.lift = LiftLaw::PowerLaw { xi, alpha };
    let prepared = PreparedTheory::new(&input).unwrap();
    let sol = prepared.solve_rbc(ht, 0.0).unwrap();
    let max = sol.phi.iter().copied().fold(0.0, f64::max);
    // The front: the profile's linear extrapolation to zero from the first two nodes above 5 % of its
    // maximum (below that level the Galerkin solution carries its small undershoot at the kink).
    let first = sol.phi.iter().position(|&p| p > 0.05 * max).unwrap();
    let (za, zb, pa, pb) = (
        sol.z[first],
        sol.z[first + 1],
        sol.phi[first],
        sol.phi[first + 1],
    );
    let front = za - pa * (zb - za) / (pb - pa);
    let front_err = (front - l_target).abs() / l_target;
    let mut prof_err: f64 = 0.0;
    for (z, p) in sol.z.iter().zip(&sol.phi) {
        if *z > l_target + 0.25 {
            let want = local_shear_profile(xi, alpha, 40.0, k, l_target, *z);
            prof_err = prof_err.max((p - want).abs() / max);
        }
    }
    eprintln!("wall-bounded shear: K = {k:.4e}, ξ = {xi:.4e}, front {front:.4} a vs l = {l_target} (error {front_err:.3e}), profile max error {prof_err:.3e} of max φ {max:.4}");
    assert!(front_err < 0.02, "front {front} vs {l_target}");
    assert!(prof_err < 0.02, "profile error {prof_err}");
}

/// Oracle: a trace species with Brownian diffusivity on a fixed cell profile, local limit:
/// n_P ∝ exp(−∫[K1′(n_C γ̇)′ + K2′ γ̇ n_C′]/(K1′ n_C γ̇ + D_B) dz).
#[test]
fn trace_species_matches_the_local_quadrature() {
    let s = 0.15;
    let r = 3.0 * s;
    let mut input = shear_input(gaussian_table(0.3 * s, r), r, 0.05 * s);
    let cp = gaussian_table(1.2 * s, r);
    let (k1, k2) = moments(&Interpolator::new(&cp, r), r);
    input.tables.cp = Some(cp);
    input.trace = Some(Trace::Sphere { diameter_um: 1.0 });
    let prepared = PreparedTheory::new(&input).unwrap();
    let d_b = prepared.trace_brownian_diffusivity();
    // A smooth prescribed cell profile (the theory's RBC solution is not needed for this oracle).
    let phi_c = |z: f64| 0.12 + 0.1 * (-((z - 20.0) / 6.0).powi(2)).exp();
    let mesh = prepared.mesh();
    let z = mesh.positions();
    let rbc = RbcSolution {
        ht: 0.1,
        d_bar: 0.0,
        phi: z.iter().map(|&z| phi_c(z)).collect(),
        z,
        residual: 0.0,
        history: vec![],
    };
    let trace = prepared.solve_trace(&rbc).unwrap();
    // Local formula in terms of φ_C = V_C n_C, integrated from the centerline.
    let (a1, a2) = (k1 / CELL_VOLUME, k2 / CELL_VOLUME);
    let dphi = |z: f64| (phi_c(z + 1e-5) - phi_c(z - 1e-5)) / 2e-5;
    let log_ratio = |z: f64| {
        let n = 2000;
        let h = (20.0 - z) / n as f64;
        -(0..n)
            .map(|i| {
                let y = z + (i as f64 + 0.5) * h;
                (a1 * dphi(y) + a2 * dphi(y)) / (a1 * phi_c(y) + d_b) * h
            })
            .sum::<f64>()
    };
    let center = trace.relative_at(20.0);
    let mut err: f64 = 0.0;
    let mut span: f64 = 0.0;
    for zz in [3.0, 6.0, 10.0, 14.0, 17.0] {
        let got = trace.relative_at(zz) / center;
        // ln n(z) − ln n(L) = ∫_z^L (…) dz: integrating from z up to the centerline.
        let want = (-log_ratio(zz)).exp();
        err = err.max((got / want - 1.0).abs());
        span = span.max((want - 1.0).abs());
    }
    eprintln!("trace oracle: D_B = {d_b:.3e}, K1' = {a1:.3e}, K2' = {a2:.3e}, profile varies by {span:.3}, max relative error {err:.3e}");
    assert!(span > 0.1, "the test profile should vary: {span}");
    assert!(err < 0.02, "trace profile error {err}");
}

/// Lift against multibody diffusion alone (a zero Δ table): u φ = D̄ γ̇ φ′, a smooth exact profile.
fn lift_diffusion_input(element: f64, flow: FlowKind) -> TheoryInput {
    let mut input = synthetic::input(12.0, flow, None);
    let zero = DeltaTable::from_fn(
        vec![0.0, 10.0],
        vec![0.0, 3.0],
        vec![0.0, 3.0],
        |_, _, _| (0.0, 0.0),
    );
    input.tables = Tables {
        cc: zero,
        cp: None,
        pp: None,
    };
    input.element_size = element;
    input
}

/// The L2 error of the P1 interpolant of `sol` over the elements that start at or above `from`.
fn l2_error(sol: &RbcSolution, exact: &dyn Fn(f64) -> f64, from: f64) -> f64 {
    let mesh = Mesh::from_nodes(sol.z.clone());
    let mut e2 = 0.0;
    for e in (0..mesh.n).filter(|&e| mesh.node(e) >= from - 1e-12) {
        for (z, w) in mesh.element_rule(e, 4, false) {
            let d = mesh.eval(&sol.phi, z) - exact(z);
            e2 += w * d * d;
        }
    }
    e2.sqrt()
}

/// The closed form of lift against multibody diffusion, φ ∝ exp(−∫_z^L u_lift/(D̄γ̇) ds) normalized to
/// the hematocrit: the integral accumulated by Simpson's rule on a grid graded toward the wall
/// (s_i = L (i/M)⁴), plus one Simpson panel from z to the grid point above it; the mass by a fine
/// midpoint rule.
fn lift_diffusion_exact(input: &TheoryInput, ht: f64, d_bar: f64) -> impl Fn(f64) -> f64 {
    let channel = Channel::new(input);
    let half = channel.half;
    let rate = move |y: f64| channel.lift(y) / (d_bar * channel.gamma(y));
    let simpson =
        move |a: f64, b: f64| (b - a) / 6.0 * (rate(a) + 4.0 * rate(0.5 * (a + b)) + rate(b));
    let m = 20000;
    let grid: Vec<f64> = (0..=m)
        .map(|i| half * (i as f64 / m as f64).powi(4))
        .collect();
    // above[i] = ∫_{grid[i]}^L.
    let mut above = vec![0.0; m + 1];
    for i in (1..m).rev() {
        above[i] = above[i + 1] + simpson(grid[i], grid[i + 1]);
    }
    let shape = move |z: f64| {
        if z <= 0.0 {
            return 0.0;
        }
        let k = grid.partition_point(|&g| g <= z).min(m);
        (-(above[k] + simpson(z, grid[k]))).exp()
    };
    let n = 20000;
    let mass: f64 = (0..n)
        .map(|i| shape((i as f64 + 0.5) * half / n as f64) * half / n as f64)
        .sum::<f64>()
        / half;
    move |z: f64| ht * shape(z) / mass
}

/// The closed form of lift + D̄ in Poiseuille and wall-bounded shear flow at D̄ = 0.05, 0.2, 0.5, 1.
/// The exponentially fitted flux makes the nodal ratios exact and the fitted profile's mass exact up
/// to its quadrature, so the nodes match the closed form to the reference's own accuracy at every
/// element size (asserted: 1e-5 of max φ, against the 1e-2), and refinement has nothing to
/// show there. Between the nodes the P1 interpolant converges at second order away from the wall
/// element (asserted over z ≥ a/8 for a/8 → a/16 → a/32); inside the wall element, where the layer
/// exp(−c z^{1−α}/D̄) is thinner than the element at large D̄, no P1 function follows it (printed).
#[test]
fn lift_against_multibody_diffusion_matches_its_closed_form() {
    let ht = 0.2;
    for flow in [FlowKind::Poiseuille, FlowKind::Shear] {
        for d_bar in [0.05, 0.2, 0.5, 1.0] {
            let exact = lift_diffusion_exact(&lift_diffusion_input(1.0 / 16.0, flow), ht, d_bar);
            let (mut nodal, mut l2, mut l2_wall) = (Vec::new(), Vec::new(), Vec::new());
            for h in [1.0 / 8.0, 1.0 / 16.0, 1.0 / 32.0] {
                let prepared = PreparedTheory::new(&lift_diffusion_input(h, flow)).unwrap();
                let sol = prepared.solve_rbc(ht, d_bar).unwrap();
                let peak = sol.z.iter().map(|&z| exact(z)).fold(0.0, f64::max);
                nodal.push(
                    sol.z
                        .iter()
                        .zip(&sol.phi)
                        .map(|(&z, p)| (p - exact(z)).abs() / peak)
                        .fold(0.0, f64::max),
                );
                l2.push(l2_error(&sol, &exact, 1.0 / 8.0));
                l2_wall.push(l2_error(&sol, &exact, 0.0));
            }
            let r1 = (l2[0] / l2[1]).log2();
            let r2 = (l2[1] / l2[2]).log2();
            eprintln!(
                "{flow:?}, D̄ = {d_bar}: max nodal error / max φ {:.1e} {:.1e} {:.1e} (a/8, a/16, a/32); L2 of the interpolant over z ≥ a/8 {:.2e} {:.2e} {:.2e}, rates {r1:.2}, {r2:.2}; with the wall element {:.2e} {:.2e} {:.2e}",
                nodal[0], nodal[1], nodal[2], l2[0], l2[1], l2[2], l2_wall[0], l2_wall[1], l2_wall[2]
            );
            assert!(
                nodal.iter().all(|&e| e < 1e-5),
                "{flow:?}, D̄ = {d_bar}: {nodal:?}"
            );
            assert!(
                r1 > 1.8 && r2 > 1.8,
                "{flow:?}, D̄ = {d_bar}: rates {r1}, {r2} ({l2:?})"
            );
        }
    }
}
