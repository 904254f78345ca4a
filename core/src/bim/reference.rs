//! Closed-form resistances of rigid bodies in unbounded Stokes flow (µ = 1), the references of
//! `hemoflux validate rigid`, and the table of those reference cases.

use std::f64::consts::PI;
use std::time::Instant;

use serde::Serialize;

use crate::geometry::error::GeometryError;
use crate::geometry::shapes::{platelet, platelet_semi_axes, sphere};

/// Brenner's (1961) exact drag λ = F/(6πµaU) of a sphere of radius a moving at U normal to a plane
/// at center distance `h` (in a; h > 1), by the bispherical series
/// λ = (4/3) sinh α Σ_{n≥1} n(n+1)/((2n−1)(2n+3)) (N_n/D_n − 1), cosh α = h, summed until a term is
/// below 1e-15 of the sum: with `no_slip` the wall (N_n = 2 sinh(2n+1)α + (2n+1) sinh 2α,
/// D_n = 4 sinh²(n+½)α − (2n+1)² sinh²α), without it a free plane surface (zero normal velocity
/// and shear stress: N_n = 4 cosh²(n+½)α + (2n+1)² sinh²α, D_n = 2 sinh(2n+1)α − (2n+1) sinh 2α),
/// which is the midplane of two equal spheres approaching each other at ±U, so that the free case
/// is the squeeze resistance of a pair at surface gap 2(h − 1). The series needs about 3/α terms
/// (α ≈ √(2(h − 1))), at most 20 000 here (h − 1 ≥ 1e-5).
///
/// # Errors
/// `h` not finite or not in (1 + 1e-5, ∞).
pub fn brenner_normal(h: f64, no_slip: bool) -> Result<f64, String> {
    if !(h.is_finite() && h > 1.0 + 1e-5) {
        return Err(format!(
            "center distance h = {h}: must exceed 1 + 1e-5 radii"
        ));
    }
    let alpha = h.acosh();
    let (sa, s2a) = (alpha.sinh(), (2.0 * alpha).sinh());
    let mut sum = 0.0;
    for n in 1..=20_000u32 {
        let k = f64::from(2 * n + 1);
        let (numerator, denominator) = if no_slip {
            (
                2.0 * (k * alpha).sinh() + k * s2a,
                4.0 * (0.5 * k * alpha).sinh().powi(2) - (k * sa).powi(2),
            )
        } else {
            (
                4.0 * (0.5 * k * alpha).cosh().powi(2) + (k * sa).powi(2),
                2.0 * (k * alpha).sinh() - k * s2a,
            )
        };
        let nf = f64::from(n);
        let term = nf * (nf + 1.0) / ((2.0 * nf - 1.0) * (2.0 * nf + 3.0))
            * (numerator / denominator - 1.0);
        sum += term;
        if term.abs() < 1e-15 * sum.abs() {
            return Ok(4.0 / 3.0 * sa * sum);
        }
    }
    Err(format!(
        "center distance h = {h}: the series did not converge in 20 000 terms"
    ))
}

/// The finest edge of a near-contact mesh, over √gap: the gap's pressure footprint has radius of
/// order √(gap · a), and edges of 0.075 √gap resolve it (docs/bim-spec.md "Near contact").
pub const CONTACT_FINEST: f64 = 0.075;
/// How fast a near-contact mesh's edges grow with the distance from the gap (edge ≤ 0.3 d): the
/// flat triangles' inset from the sphere, of order edge², then stays below a fraction of the local
/// gap ε + d² where the lubrication pressure lives.
pub const CONTACT_GRADING: f64 = 0.3;

/// The squeeze resistance F/(6πµaU) of two unit spheres at surface gap `gap` pushed together at ±U
/// in free space (Brenner's free-surface quantity, [`brenner_normal`] at h = 1 + gap/2), each
/// meshed by [`graded_icosphere`](crate::geometry::graded_icosphere) from `level` toward the other
/// with the finest edge `finest` and `grading`; returns it with the GMRES iterations and the
/// vertices of one sphere.
///
/// # Errors
/// A mesh that cannot be built or a failed solve.
pub fn squeeze_resistance(
    gap: f64,
    level: u32,
    finest: f64,
    grading: f64,
) -> Result<(f64, usize, usize), String> {
    use super::periodic::{Body, Domain, RigidSystem};
    let d = 2.0 + gap;
    let mut bodies = Vec::with_capacity(2);
    for (c, focus) in [
        ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        ([d, 0.0, 0.0], [-1.0, 0.0, 0.0]),
    ] {
        let mesh = crate::geometry::graded_icosphere(level, focus, finest, grading)
            .map_err(mesh_error)?
            .translated(c);
        bodies.push(Body { mesh, center: c });
    }
    let vertices = bodies[0].mesh.n_vertices();
    let system = RigidSystem::new(bodies, Domain::Free).map_err(|e| e.to_string())?;
    let m = system
        .mobility(
            &[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
            &[[0.0; 3]; 2],
            &|_| [0.0; 3],
        )
        .map_err(|e| e.to_string())?;
    let u = 0.5 * (m.bodies[0].0[0] - m.bodies[1].0[0]);
    Ok((1.0 / (6.0 * PI * u), m.iterations, vertices))
}

/// Oberbeck's ellipsoid integrals χ0 = ∫₀^∞ dλ/Δ and α_i = ∫₀^∞ dλ/((a_i² + λ)Δ),
/// Δ² = Π_j (a_j² + λ), by composite 5-point Gauss–Legendre after λ = L ((1 − v)⁻² − 1), which makes
/// the integrands smooth on [0, 1] (L the largest a_j²).
pub fn oberbeck(a: [f64; 3]) -> (f64, [f64; 3]) {
    let l = a.iter().fold(0.0f64, |m, x| m.max(x * x));
    let nodes = [
        (-0.906_179_845_938_664, 0.236_926_885_056_189),
        (-0.538_469_310_105_683, 0.478_628_670_499_366),
        (0.0, 0.568_888_888_888_889),
        (0.538_469_310_105_683, 0.478_628_670_499_366),
        (0.906_179_845_938_664, 0.236_926_885_056_189),
    ];
    let m = 400;
    let (mut chi, mut alpha) = (0.0, [0.0; 3]);
    for s in 0..m {
        for (x, w) in nodes {
            let v = (s as f64 + 0.5 * (x + 1.0)) / m as f64;
            let dv = 0.5 * w / m as f64;
            let lam = l * (1.0 / ((1.0 - v) * (1.0 - v)) - 1.0);
            let jac = 2.0 * l / ((1.0 - v) * (1.0 - v) * (1.0 - v));
            let delta = ((a[0] * a[0] + lam) * (a[1] * a[1] + lam) * (a[2] * a[2] + lam)).sqrt();
            chi += dv * jac / delta;
            for i in 0..3 {
                alpha[i] += dv * jac / ((a[i] * a[i] + lam) * delta);
            }
        }
    }
    (chi, alpha)
}

/// Drag per unit velocity of an ellipsoid with semi-axes `a` translating along axis `i` (Oberbeck 1876):
/// F = 16π U/(χ0 + α_i a_i²). 6π for the unit sphere.
pub fn ellipsoid_drag(a: [f64; 3], i: usize) -> f64 {
    let (chi, alpha) = oberbeck(a);
    16.0 * PI / (chi + alpha[i] * a[i] * a[i])
}

/// Torque per unit angular velocity of an ellipsoid rotating about axis `i` (Jeffery 1922):
/// T = 16π (a_j² + a_k²)/(3 (a_j² α_j + a_k² α_k)). 8π for the unit sphere.
pub fn ellipsoid_torque(a: [f64; 3], i: usize) -> f64 {
    let (_, alpha) = oberbeck(a);
    let (j, k) = ((i + 1) % 3, (i + 2) % 3);
    16.0 * PI * (a[j] * a[j] + a[k] * a[k])
        / (3.0 * (a[j] * a[j] * alpha[j] + a[k] * a[k] * alpha[k]))
}

/// One row of the validation table.
#[derive(Debug, Clone, Serialize)]
pub struct Case {
    /// What is computed.
    pub case: String,
    /// The reference value.
    pub reference: f64,
    /// The computed value.
    pub computed: f64,
    /// |computed/reference − 1|.
    pub relative_error: f64,
    /// Icosphere level of the mesh.
    pub level: u32,
    /// Seconds spent (assembly, factorization and solves).
    pub seconds: f64,
}

impl Case {
    /// A case with its relative error |computed/reference − 1|.
    pub fn new(case: String, reference: f64, computed: f64, level: u32, seconds: f64) -> Self {
        Case {
            case,
            reference,
            computed,
            relative_error: (computed / reference - 1.0).abs(),
            level,
            seconds,
        }
    }
}

/// The rigid-body cases: unit sphere and platelet spheroid in free space (drag and torque), and
/// simple cubic arrays of spheres (K(φ)), from the completed double layer at mesh `level`.
///
/// # Errors
/// A mesh that cannot be built or a solve that fails, with the case it belongs to.
pub fn rigid_cases(level: u32) -> Result<Vec<Case>, String> {
    let mut out = Vec::new();
    let bodies = [
        (
            "sphere",
            sphere(level, 1.0).map_err(mesh_error)?,
            [1.0, 1.0, 1.0],
        ),
        (
            "platelet",
            platelet(level).map_err(mesh_error)?,
            platelet_semi_axes(),
        ),
    ];
    for (name, mesh, axes) in bodies {
        let t0 = Instant::now();
        let r = super::rigid::resistance(&mesh, [0.0; 3])
            .ok_or_else(|| format!("{name} in free space: the resistance solve failed"))?;
        let seconds = t0.elapsed().as_secs_f64();
        let rows: [(&str, usize, f64); 4] = [
            ("drag across the axis", 0, ellipsoid_drag(axes, 0)),
            ("drag along the axis", 2, ellipsoid_drag(axes, 2)),
            ("torque across the axis", 3, ellipsoid_torque(axes, 0)),
            ("torque about the axis", 5, ellipsoid_torque(axes, 2)),
        ];
        for (what, k, reference) in rows {
            let computed = r[k][k];
            out.push(Case::new(
                format!("{name} in free space: {what}"),
                reference,
                computed,
                level,
                seconds,
            ));
        }
    }
    for (phi, reference, source) in CUBIC_ARRAYS {
        let t0 = Instant::now();
        let (k, _) = super::periodic::cubic_array_drag(phi, level, 1e-6)
            .map_err(|e| format!("simple cubic array, φ = {phi}: {e}"))?;
        out.push(Case::new(
            format!("simple cubic array, φ = {phi}: K ({source})"),
            reference,
            k,
            level,
            t0.elapsed().as_secs_f64(),
        ));
    }
    Ok(out)
}

/// Every reference case of the rigid solver: [`rigid_cases`] and then [`wall_cases`].
///
/// # Errors
/// As either.
pub fn all_rigid_cases(level: u32) -> Result<Vec<Case>, String> {
    let mut cases = rigid_cases(level)?;
    cases.extend(wall_cases(level)?);
    Ok(cases)
}

fn mesh_error(e: GeometryError) -> String {
    format!("mesh: {e}")
}

/// Simple cubic arrays: (φ, K, source). docs/references.md "Simple cubic arrays": the dilute series
/// of Hasimoto (1959) and Sangani & Acrivos (1982) below φ = 0.027, Zick & Homsy (1982, Table 2)
/// from there on; φ = π/6 (touching spheres, K = 42.1) is out of reach of a boundary-integral
/// method.
pub const CUBIC_ARRAYS: [(f64, f64, &str); 8] = [
    (0.001, 1.2121, "Hasimoto series"),
    (0.008, 1.5246, "Hasimoto series"),
    (0.027, 2.008, "Zick & Homsy"),
    (0.064, 2.810, "Zick & Homsy"),
    (0.125, 4.292, "Zick & Homsy"),
    (0.216, 7.442, "Zick & Homsy"),
    (0.343, 15.4, "Zick & Homsy"),
    (0.45, 28.1, "Zick & Homsy"),
];

/// λ⊥ = F/(6π a U) of a unit sphere pushed toward the wall of an L × L × L_z periodic box (wall
/// spacing `spacing`, icosphere `level`) at height `h`, with the GMRES iterations: the quantity of
/// Brenner's (1961) normal-approach drag.
///
/// # Errors
/// A box, spacing or mesh that cannot be built, or a failed solve.
pub fn wall_normal_drag(
    lat: f64,
    lz: f64,
    h: f64,
    spacing: f64,
    level: u32,
) -> Result<(f64, usize), String> {
    let sys = sphere_over_wall(
        lat,
        lz,
        h,
        spacing,
        level,
        super::coupling::LateralMean::Kept,
    )?;
    let m = sys
        .mobility(&[[0.0, 0.0, -1.0]], &[[0.0; 3]], &|_| [0.0; 3])
        .map_err(|e| e.to_string())?;
    Ok((1.0 / (6.0 * PI * -m.bodies[0].0[2]), m.iterations))
}

/// A unit sphere at height `h` over the wall of an L × L × L_z box (wall spacing `spacing`, the
/// lateral mean `mean`, Ewald tolerance 1e-6, the bodies' split ξ from
/// [`super::periodic::xi_for_box`]), centred in the plane.
///
/// # Errors
/// A box, wall spacing or mesh that cannot be built.
pub fn sphere_over_wall(
    lat: f64,
    lz: f64,
    h: f64,
    spacing: f64,
    level: u32,
    mean: super::coupling::LateralMean,
) -> Result<super::periodic::RigidSystem, String> {
    let xi = super::periodic::xi_for_box(lat * lat * lz);
    sphere_over_wall_split(lat, lz, h, spacing, level, mean, xi)
}

/// [`sphere_over_wall`] with the bodies' Ewald splitting parameter `xi` (1/a) instead of
/// [`super::periodic::xi_for_box`]'s, for studies of the split itself.
///
/// # Errors
/// As [`sphere_over_wall`], and a `xi` that is not positive and finite.
pub fn sphere_over_wall_split(
    lat: f64,
    lz: f64,
    h: f64,
    spacing: f64,
    level: u32,
    mean: super::coupling::LateralMean,
    xi: f64,
) -> Result<super::periodic::RigidSystem, String> {
    use super::periodic::{Body, RigidSystem};
    use super::wall::WallOperator;
    use crate::stokes::{DirectEwald, EwaldParams, PeriodicBox};
    let bx = PeriodicBox::new([lat, lat, lz]).map_err(|e| e.to_string())?;
    let params = EwaldParams::from_tolerance(1e-6, xi).map_err(|e| e.to_string())?;
    let ewald = DirectEwald::new(bx, params).map_err(|e| e.to_string())?;
    let wall = WallOperator::new(bx, spacing, 1e-10).map_err(|e| e.to_string())?;
    let c = [0.5 * lat, 0.5 * lat, h];
    let mesh = sphere(level, 1.0).map_err(mesh_error)?.translated(c);
    RigidSystem::with_wall(
        vec![Body { mesh, center: c }],
        ewald,
        std::sync::Arc::new(wall),
        mean,
    )
    .map_err(|e| e.to_string())
}

/// Brenner's λ⊥ (docs/references.md "One wall, normal approach") with the box and wall spacing each
/// is computed in: (h/a, λ⊥, L, L_z, spacing).
pub const BRENNER_CASES: [(f64, f64, f64, f64, f64); 5] = [
    (3.0, 1.5692, 24.0, 24.0, 0.5),
    (2.0, 2.1255, 16.0, 16.0, 0.5),
    (1.5, 3.2054, 16.0, 16.0, 0.25),
    (1.25, 5.3053, 16.0, 16.0, 0.125),
    (1.1, 11.459, 12.0, 12.0, 0.0625),
];

/// The lateral box L and height L_z for GCB's functions: a force along the wall is felt by its
/// lateral images and the wall's far side, errors that fall as 1/L² in boxes of this shape (at
/// h/a = 3.7622, Ft* is 4.5 % high in 32 × 32 × 16, 0.95 % in 64 × 64 × 32 and 0.49 % in
/// 96 × 96 × 48; docs/bim-spec.md "Motion parallel to the wall").
pub const GCB_BOX: [f64; 2] = [64.0, 32.0];

/// Faxén's midplane drag between two walls (docs/references.md "Between two walls (Faxén)"),
/// (β, F/6πµaU, L): β = a/l for the channel of height 2l = 2a/β, in an L × L × 2l box.
pub const FAXEN: [(f64, f64, f64); 2] = [(0.2, 1.2456, 96.0), (0.5, 1.7918, 96.0)];

/// The wall cases: Brenner's normal-approach drag of a sphere, each in the box of
/// [`BRENNER_CASES`]; GCB's functions and the free sphere in shear at the heights of [`GCB`], in the
/// box [`GCB_BOX`] with wall spacing a/4; Faxén's midplane drag between two walls ([`FAXEN`], wall
/// spacing a/4); the sphere at icosphere `level`.
///
/// # Errors
/// As [`wall_normal_drag`], with the case it belongs to.
pub fn wall_cases(level: u32) -> Result<Vec<Case>, String> {
    let mut out = Vec::new();
    for (h, reference, lat, lz, spacing) in BRENNER_CASES {
        let t0 = Instant::now();
        let (lam, _) = wall_normal_drag(lat, lz, h, spacing, level)
            .map_err(|e| format!("normal approach at h/a = {h}: {e}"))?;
        out.push(Case::new(format!(
                "sphere toward one wall, h/a = {h}: λ⊥ (Brenner; box {lat} × {lat} × {lz}, wall spacing {spacing})"
            ), reference, lam, level, t0.elapsed().as_secs_f64()));
    }
    let kept = super::coupling::LateralMean::Kept;
    let [lat, lz] = GCB_BOX;
    for (h, ft, tt, tr, fs, ts) in GCB {
        let t0 = Instant::now();
        let (got, _) = wall_parallel_in(GCB_BOX, h, 0.25, level, kept)
            .map_err(|e| format!("sphere parallel to the wall at h/a = {h}: {e}"))?;
        let seconds = t0.elapsed().as_secs_f64();
        let (uf, wf) = gcb_free_sphere(h, ft, tt, tr, fs, ts);
        let rows = [
            ("Ft* (translation)", ft, got[0]),
            ("Tr* (rotation)", tr, got[2]),
            ("Fs* (fixed in shear)", fs, got[3]),
            ("Ts* (fixed in shear)", ts, got[4]),
            ("free in shear: U/γ̇h", uf / h, got[5]),
            ("free in shear: Ω/γ̇", wf, got[6]),
        ];
        for (what, reference, computed) in rows {
            out.push(Case::new(format!("sphere near one wall, h/a = {h}: {what} (Goldman, Cox & Brenner; box {lat} × {lat} × {lz}, wall spacing 0.25)"), reference, computed, level, seconds));
        }
    }
    for (beta, reference, lat) in FAXEN {
        let t0 = Instant::now();
        let drag = midplane_drag(beta, lat, 0.25, level)
            .map_err(|e| format!("sphere between two walls at β = {beta}: {e}"))?;
        let lz = 2.0 / beta;
        out.push(Case::new(format!("sphere midway between two walls, β = {beta}: F/6πµaU (Faxén; box {lat} × {lat} × {lz}, wall spacing 0.25)"), reference, drag, level, t0.elapsed().as_secs_f64()));
    }
    Ok(out)
}

/// The first wall reflection of a unit point force along x at height `z` in an L × L × L_z box
/// with the wall z = 0 ≡ L_z (wall spacing `spacing`), as 6πµ d u_R·e_x with d the distance to the
/// nearer wall: the O(a/d) coefficient of a small sphere's drag, Lorentz's −9/16 for one wall and
/// Faxén's −1.004 at the midplane between two. The wall's traction f = −W⁻¹ G·F cancels the
/// periodic Stokeslet G on the nodes (the channel's flow-rate-fixed kernels); the reflected flow at
/// the force is the nodes' single layer there by the point rule (whose error falls as e^{−2πd/h}
/// at a distance d from a wall of spacing h, so d of [`super::coupling::LOCAL_HEIGHT`] spacings or
/// more is required: 1e-8 at three) plus the regular part of the periodic Stokeslet, taken 1e-4 a
/// off the force (its error O(1e-8), the part being even).
///
/// # Errors
/// A box or spacing that cannot be built, or a height outside the channel or closer to the wall
/// than [`super::coupling::LOCAL_HEIGHT`] spacings.
pub fn first_reflection(lat: f64, lz: f64, z: f64, spacing: f64) -> Result<f64, String> {
    use super::wall::WallOperator;
    use crate::stokes::Singularity;
    use crate::stokes::{stokeslet_apply, DirectEwald, EwaldParams, Parallelism, PeriodicBox};
    let d = z.min(lz - z);
    let closest = super::coupling::LOCAL_HEIGHT * spacing;
    if d.is_nan() || d < closest {
        return Err(format!(
            "height {z} is outside the channel (0, {lz}) or within {closest} of its wall"
        ));
    }
    let bx = PeriodicBox::new([lat, lat, lz]).map_err(|e| e.to_string())?;
    // No mesh here to integrate the remainder over: the smallest split, the fewest waves.
    let xi = super::periodic::XI_WIDE_FLOOR;
    let params = EwaldParams::from_tolerance(1e-8, xi).map_err(|e| e.to_string())?;
    let ewald = DirectEwald::new(bx, params).map_err(|e| e.to_string())?;
    let wall = WallOperator::new(bx, spacing, 1e-10).map_err(|e| e.to_string())?;
    let par = Parallelism::Threads(crate::threads());
    let x0 = [0.5 * lat, 0.5 * lat, z];
    let force = Singularity {
        force: [1.0, 0.0, 0.0],
        ..Default::default()
    };
    let nodes = wall.nodes();
    let mut g = vec![[0.0; 3]; nodes.len()];
    let failed = |e: crate::stokes::StokesError| e.to_string();
    ewald
        .evaluate_singularities(&[x0], &[force], &nodes, par, &mut g)
        .map_err(failed)?;
    let area = spacing * spacing;
    let point_forces: Vec<Singularity> = wall
        .solve(&g)
        .iter()
        .map(|f| Singularity {
            force: f.map(|c| -c * area),
            ..Default::default()
        })
        .collect();
    let eps = 1e-4;
    let mut u = [[0.0; 3]; 2];
    let off = [x0[0] + eps, x0[1], x0[2]];
    ewald
        .evaluate_singularities(&[x0], &[force], &[off], par, &mut u[..1])
        .map_err(failed)?;
    ewald
        .evaluate_singularities(&nodes, &point_forces, &[x0], par, &mut u[1..])
        .map_err(failed)?;
    let images = u[0][0] - stokeslet_apply([eps, 0.0, 0.0], force.force)[0] / (8.0 * PI);
    Ok(6.0 * PI * d * (images + u[1][0]))
}

/// F/(6πµaU) of a unit sphere pushed along x midway between the two walls of the channel of
/// height 2/β (the box's wall z = 0 ≡ L_z bounds it on both sides), in an L × L × 2/β box with
/// wall spacing `spacing` and the channel's flow-rate-fixed kernels.
///
/// # Errors
/// β outside (0, 1) (the sphere would not fit), a box, spacing or mesh that cannot be built, or a
/// failed solve.
pub fn midplane_drag(beta: f64, lat: f64, spacing: f64, level: u32) -> Result<f64, String> {
    if !(beta > 0.0 && beta < 1.0) {
        return Err(format!("β: must lie in (0, 1), got {beta}"));
    }
    let lz = 2.0 / beta;
    let kept = super::coupling::LateralMean::Kept;
    let sys = sphere_over_wall(lat, lz, 0.5 * lz, spacing, level, kept)?;
    let m = sys
        .mobility(&[[1.0, 0.0, 0.0]], &[[0.0; 3]], &|_| [0.0; 3])
        .map_err(|e| e.to_string())?;
    Ok(1.0 / (6.0 * PI * m.bodies[0].0[0]))
}

/// Goldman, Cox & Brenner's (1967) resistance functions of a sphere near one wall
/// (docs/references.md "One wall, parallel translation and rotation"):
/// (h/a, Ft*, Tt*, Tr*, Fs*, Ts*).
pub const GCB: [(f64, f64, f64, f64, f64, f64); 3] = [
    (3.7622, 1.1738, 0.0004, 1.0059, 1.1671, 0.9971),
    (2.3524, 1.3079, 0.0026, 1.0250, 1.2780, 0.9901),
    (1.5431, 1.5675, 0.0146, 1.0998, 1.4391, 0.9742),
];

/// The translation and angular velocity (U/γ̇, Ω/γ̇) of a force- and torque-free sphere at height `h`
/// in the shear γ̇ z e_x over a wall, from GCB's functions: the force and torque on the sphere are
/// F = 6π(−Ft* U + (4/3)Tt* Ω + h Fs* γ̇) and T = 8π(Tt* U − Tr* Ω + Ts* γ̇/2) (the resistance matrix
/// is symmetric; a sphere sliding along the wall is torqued in the rolling sense), and both vanish.
pub fn gcb_free_sphere(h: f64, ft: f64, tt: f64, tr: f64, fs: f64, ts: f64) -> (f64, f64) {
    let (a11, a12, a21, a22) = (6.0 * ft, -8.0 * tt, -8.0 * tt, 8.0 * tr);
    let (b1, b2) = (6.0 * h * fs, 4.0 * ts);
    let det = a11 * a22 - a12 * a21;
    ((b1 * a22 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det)
}

/// A sphere at height `h` over the wall of an L × L × L periodic box (wall spacing `spacing`, the
/// channel's flow-rate-fixed kernels): its GCB functions from three solves (translation along x,
/// rotation about y, the free sphere in the Couette flow γ̇ = 1), as
/// (Ft*, Tt*, Tr*, Fs*, Ts*, U/γ̇h, Ω/γ̇) of the free sphere, and the iterations.
///
/// # Errors
/// A box, spacing or mesh that cannot be built, or a failed solve.
pub fn wall_parallel(
    lat: f64,
    h: f64,
    spacing: f64,
    level: u32,
) -> Result<([f64; 7], usize), String> {
    let kept = super::coupling::LateralMean::Kept;
    wall_parallel_in([lat, lat], h, spacing, level, kept)
}

/// [`wall_parallel`] in an L × L × L_z box (`sides` = [L, L_z]) with the lateral mean `mean`.
///
/// # Errors
/// As [`wall_parallel`].
pub fn wall_parallel_in(
    sides: [f64; 2],
    h: f64,
    spacing: f64,
    level: u32,
    mean: super::coupling::LateralMean,
) -> Result<([f64; 7], usize), String> {
    let [lat, lz] = sides;
    let sys = sphere_over_wall(lat, lz, h, spacing, level, mean)?;
    let solve = |f: [f64; 3], t: [f64; 3], shear: bool| {
        sys.mobility(&[f], &[t], &|x| {
            if shear {
                [x[2], 0.0, 0.0]
            } else {
                [0.0; 3]
            }
        })
        .map_err(|e| e.to_string())
    };
    let a = solve([1.0, 0.0, 0.0], [0.0; 3], false)?;
    let b = solve([0.0; 3], [0.0, 1.0, 0.0], false)?;
    let s = solve([0.0; 3], [0.0; 3], true)?;
    // Mobility of (U_x, Ω_y) for (F_x, T_y) exerted on the fluid, and its inverse R: the force and
    // torque on the sphere for a motion are −R (U, Ω).
    let m = [
        [a.bodies[0].0[0], b.bodies[0].0[0]],
        [a.bodies[0].1[1], b.bodies[0].1[1]],
    ];
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let r = [
        [m[1][1] / det, -m[0][1] / det],
        [-m[1][0] / det, m[0][0] / det],
    ];
    let (uf, wf) = (s.bodies[0].0[0], s.bodies[0].1[1]);
    // Held fixed in the shear, the sphere feels what moving it at (U_f, Ω_f) in still fluid costs.
    let f_fixed = r[0][0] * uf + r[0][1] * wf;
    let t_fixed = r[1][0] * uf + r[1][1] * wf;
    let out = [
        r[0][0] / (6.0 * PI),
        -r[1][0] / (8.0 * PI),
        r[1][1] / (8.0 * PI),
        f_fixed / (6.0 * PI * h),
        t_fixed / (4.0 * PI),
        uf / h,
        wf,
    ];
    Ok((out, a.iterations + b.iterations + s.iterations))
}

/// The membrane cases of `hemoflux validate membrane`: uniaxial tension of the discrete laws against
/// the closed forms and the tabulated T1/Gs of docs/references.md "Uniaxial tension"; a spherical
/// capsule in simple shear at mesh `level` against small-deformation theory (Ca_G = 0.01, both
/// laws: D and the inclination π/4) and against Ramanujan & Pozrikidis (1998) at Ca_E = 0.05
/// (D ≈ 0.261).
///
/// # Errors
/// A capsule run that fails, with the case it belongs to.
pub fn membrane_cases(level: u32) -> Result<Vec<Case>, String> {
    use super::cell::{small_deformation_d, CellRun, DEFAULT_CFL};
    use crate::membrane::{patch_tensions, Law};
    let mut out = Vec::new();
    let nh = Law::NeoHookean { es: 3.0 };
    let sk = Law::Skalak { gs: 1.0, c: 1.0 };
    for (name, law, e1, table) in [
        ("neo-Hookean", nh, 0.1, 0.2743),
        ("neo-Hookean", nh, 0.3, 0.7197),
        ("Skalak C = 1", sk, 0.1, 0.3160),
        ("Skalak C = 1", sk, 0.3, 1.0703),
        ("Skalak C = 1", sk, 0.5, 2.0448),
    ] {
        let t0 = Instant::now();
        let l1 = (1.0f64 + 2.0 * e1).sqrt();
        let (l2, closed) = law.uniaxial(l1);
        let (t1, _) = patch_tensions(law, l1, l2);
        let seconds = t0.elapsed().as_secs_f64();
        for (what, reference) in [("closed form", closed), ("table, 4 digits", table)] {
            out.push(Case::new(
                format!("uniaxial tension, {name}, e1 = {e1}: T1/Gs ({what})"),
                reference,
                t1,
                0,
                seconds,
            ));
        }
    }
    let capsule = |law: Law, ca: f64, strain: f64| {
        CellRun::capsule(law, ca, level, strain, DEFAULT_CFL)
            .run()
            .map_err(|e| format!("capsule at Ca = {ca}: {e}"))
    };
    for (name, law) in [("neo-Hookean", nh), ("Skalak C = 1", sk)] {
        let r = capsule(law, 0.01, 2.0)?;
        out.push(Case::new(format!("capsule in shear, {name}, Ca_G = 0.01: D (Barthès-Biesel & Rallison, (25/12) Ca_G)"), small_deformation_d(law, 0.01), r.last.taylor_d, level, r.seconds));
        out.push(Case::new(
            format!("capsule in shear, {name}, Ca_G = 0.01: inclination (π/4 as Ca → 0)"),
            PI / 4.0,
            r.last.inclination_rad,
            level,
            r.seconds,
        ));
    }
    let r = capsule(nh, 0.15, 12.0)?;
    out.push(Case::new("capsule in shear, neo-Hookean, Ca_E = 0.05 (Ca_G = 0.15), strain 12: D (Ramanujan & Pozrikidis 1998)".into(), 0.261, r.last.taylor_d, level, r.seconds));
    {
        let t0 = Instant::now();
        let run = CellRun::rbc_at_rest(level, 100.0);
        let eq = run
            .equilibrium(1e-8)
            .map_err(|e| format!("red blood cell at rest: {e}"))?;
        let r = run
            .run_from(Some(&eq.mesh))
            .map_err(|e| format!("red blood cell at rest: {e}"))?;
        let diameter = |x: &[crate::geometry::vec3::Vec3]| crate::membrane::stretch::extent(x, 0);
        let end = eq
            .mesh
            .moved(r.final_vertices.clone())
            .map_err(mesh_error)?;
        out.push(Case::new(format!("red blood cell at rest from its equilibrium, t = 100 µa/Gs: diameter, a (at t = 0; largest vertex displacement {:.1e} a, must stay < 1e-3)", r.max_displacement), diameter(eq.mesh.vertices()), diameter(end.vertices()), level, t0.elapsed().as_secs_f64()));
    }
    for (force_pn, axial, transverse) in crate::membrane::stretch::MILLS_2004 {
        let s = crate::membrane::stretch::Stretch {
            force_pn,
            level,
            ..Default::default()
        }
        .run()
        .map_err(|e| format!("stretch at {force_pn} pN: {e}"))?;
        for (what, reference, computed) in [
            ("axial", axial, s.axial_um),
            ("transverse", transverse, s.transverse_um),
        ] {
            out.push(Case::new(format!("optical tweezers, {force_pn} pN: {what} diameter, µm (Mills et al. 2004, mean)"), reference, computed, level, s.seconds));
        }
    }
    Ok(out)
}
