//! Rigid spheres near the wall of the periodic box against Brenner's (1961) normal-approach drag
//! (docs/references.md "One wall, normal approach"), and how large the box must be.
//!
//! The sphere sits at the centre of an L × L square of the wall, at height h, in a box of height L_z.
//! Two effects separate the box from a single unbounded wall:
//! - the lateral images: each is a force normal to the wall, whose far field along the wall decays as
//!   h²/ρ³ (Blake 1971), so the error falls as (a/L)³ (about λ·(h/L)³ in relative terms: larger near
//!   the wall, where λ is large);
//! - the far face of the wall at L_z − h: in the periodic channel the normal force's flow decays
//!   exponentially along the channel over one lateral period (its laterally uniform mode is the
//!   wall's null mode), so once L_z ≳ L the far face is invisible.

fn normal_drag(lat: f64, lz: f64, h: f64, spacing: f64, level: u32) -> (f64, usize) {
    super::reference::wall_normal_drag(lat, lz, h, spacing, level).unwrap()
}

/// Box size at h/a = 3 (λ⊥ = 1.5692): the lateral images' error falls from 10 % at L = 8 to 1.2 % at
/// L = 16 (a ratio of 9.2; 1/L³ gives 8), while doubling L_z from 16 to 32 at L = 8 changes λ by 0.5 %
/// (measured, release: 1.7394, 1.7308 at L = 8; 1.5877 at L = 16; 1.5771 (0.5 %) at L = 24).
#[test]
fn lateral_images_decay_as_the_cube_of_the_box_and_the_far_face_is_invisible() {
    let want = 1.5692;
    let (l8, _) = normal_drag(8.0, 16.0, 3.0, 0.5, 3);
    let (l8_tall, _) = normal_drag(8.0, 32.0, 3.0, 0.5, 3);
    let (l16, _) = normal_drag(16.0, 16.0, 3.0, 0.5, 3);
    let (e8, e16) = (l8 / want - 1.0, l16 / want - 1.0);
    eprintln!("h/a = 3: L = 8: λ {l8:.4} ({e8:+.2e}), L_z 16 → 32: {l8_tall:.4}; L = 16: λ {l16:.4} ({e16:+.2e}); error ratio {:.1} (8 for 1/L³)", e8 / e16);
    assert!(e16.abs() < 0.02, "L = 16: {l16}");
    assert!(e8 / e16 > 5.0, "images: {e8} → {e16}");
    assert!(
        (l8_tall / l8 - 1.0).abs() < 0.01,
        "far face: {l8} → {l8_tall}"
    );
}

/// Brenner's λ⊥ at h/a = 2 and 1.5 within 2 % in a 16 × 16 × 16 box (wall spacing a/2 and a/4).
/// Measured: 2.1306 against 2.1255 (0.24 %), 3.2157 against 3.2054 (0.32 %).
#[test]
fn normal_approach_matches_brenner() {
    for (h, want, spacing) in [(2.0, 2.1255, 0.5), (1.5, 3.2054, 0.25)] {
        let (lam, its) = normal_drag(16.0, 16.0, h, spacing, 3);
        let e = (lam / want - 1.0).abs();
        eprintln!("h/a = {h}: λ⊥ = {lam:.4} (Brenner {want}), error {e:.2e}, {its} iterations");
        assert!(e < 0.02, "h/a = {h}: λ = {lam}");
        assert!(its < 40);
    }
}

/// A freely suspended sphere in the shear γ̇ z e_x near the wall (the channel's Couette flow in a 16³
/// box, wall spacing a/4): its translation and rotation rates against those derived from Goldman,
/// Cox & Brenner's resistance functions ([`super::reference::gcb_free_sphere`]), within 2 %. A
/// force-free sphere's images are stresslets, whose far field along the wall decays fast, so the box
/// that suits the normal approach suits it too. Measured (release): h/a = 3.7622: U/γ̇h 0.9953 against
/// 0.9944, Ω/γ̇ 0.4975 against 0.4971; 2.3524: 0.9797/0.9777, 0.4897/0.4888; 1.5431: 0.9257/0.9218
/// (0.42 %), 0.4633/0.4618 (0.32 %).
#[test]
fn free_sphere_in_shear_near_the_wall_matches_goldman_cox_brenner() {
    use super::reference::{gcb_free_sphere, wall_parallel, GCB};
    let (h, ft, tt, tr, fs, ts) = GCB[2];
    let (got, its) = wall_parallel(16.0, h, 0.25, 3).unwrap();
    let (u, w) = gcb_free_sphere(h, ft, tt, tr, fs, ts);
    let (eu, ew) = ((got[5] / (u / h) - 1.0).abs(), (got[6] / w - 1.0).abs());
    eprintln!(
        "h/a = {h}: free sphere U/γ̇h {:.4} (GCB {:.4}), Ω/γ̇ {:.4} ({:.4}); Ft* {:.4} ({ft}), Tr* {:.4} ({tr}), Fs* {:.4} ({fs}), Ts* {:.4} ({ts}); {its} iterations",
        got[5], u / h, got[6], w, got[0], got[2], got[3], got[4]
    );
    assert!(eu < 0.02 && ew < 0.02, "{eu} {ew}");
}

/// Goldman, Cox & Brenner's functions for a sphere held or pushed along the wall at h/a = 3.7622,
/// the height where the lateral images of a tangential force weigh most, within 2 % in the
/// 64 × 64 × 32 box of `hemoflux validate wall` (wall spacing a/4, level 3, the kept mean). In
/// boxes of this shape the images' and the far side's error falls as 1/L²: Ft* is 4.5 % high at
/// L = 32 (docs/bim-spec.md "Motion parallel to the wall"). Measured (release): Ft* 1.1849 against
/// 1.1738 (0.95 %), Tr* 1.0060 (0.01 %), Fs* 1.1785 against 1.1671 (0.98 %), Ts* 1.0030 against
/// 0.9971 (0.59 %).
#[test]
fn tangential_force_near_the_wall_matches_goldman_cox_brenner_in_a_wide_box() {
    use super::reference::{wall_parallel_in, GCB, GCB_BOX};
    let (h, ft, _, tr, fs, ts) = GCB[0];
    let kept = super::coupling::LateralMean::Kept;
    let (got, its) = wall_parallel_in(GCB_BOX, h, 0.25, 3, kept).unwrap();
    let errors = [(ft, got[0]), (tr, got[2]), (fs, got[3]), (ts, got[4])].map(|(r, g)| g / r - 1.0);
    eprintln!(
        "h/a = {h}, box {GCB_BOX:?}: Ft* {:.4} ({ft}), Tr* {:.4} ({tr}), Fs* {:.4} ({fs}), Ts* {:.4} ({ts}); errors {errors:.4?}; {its} iterations",
        got[0], got[2], got[3], got[4]
    );
    assert!(errors.iter().all(|e| e.abs() < 0.02), "{errors:?}");
}

/// The wall reproduces the first reflection of a point force between two walls, Faxén's O(a/l)
/// coefficient 1.004 of the midplane drag: 6πµ l u_R = −1.01787 at L = 32 and −1.00752 at L = 64
/// (the lateral images' error falling as 1/L², 1.38 % → 0.35 %, toward −1.0041), in the channel of
/// height 4 with wall spacing a/4.
#[test]
fn the_wall_reflects_a_point_force_between_two_walls_as_faxen() {
    let c32 = super::reference::first_reflection(32.0, 4.0, 2.0, 0.25).unwrap();
    let c64 = super::reference::first_reflection(64.0, 4.0, 2.0, 0.25).unwrap();
    let (e32, e64) = (c32 / -1.004 - 1.0, c64 / -1.004 - 1.0);
    eprintln!("first reflection: L = 32 {c32:.5} ({e32:+.2e}), L = 64 {c64:.5} ({e64:+.2e})");
    assert!(e64.abs() < 5e-3, "L = 64: {c64}");
    assert!(e32 / e64 > 3.0, "images: {e32} → {e64}");
}

/// Faxén's midplane drag between two walls at β = 0.2 (the channel of height 10 a) within 2 % in a
/// 64 × 64 × 10 box (wall spacing a/4, level 3). Measured (release): 1.2567 against 1.2456 (0.89 %;
/// 0.58 % at L = 96, the images' error falling as 1/L²).
#[test]
fn midplane_drag_between_two_walls_matches_faxen_at_beta_one_fifth() {
    let drag = super::reference::midplane_drag(0.2, 64.0, 0.25, 3).unwrap();
    let e = drag / 1.2456 - 1.0;
    eprintln!("β = 0.2: F/6πµaU {drag:.4} (Faxén 1.2456), error {e:+.2e}");
    assert!(e.abs() < 0.02, "{drag}");
}

/// The flow a sphere sedimenting toward the wall induces ([`super::periodic::RigidSystem::
/// velocity_at`], the wall's response included) vanishes on the wall up to the wall's
/// discretization, and the slip falls as the wall is refined (h/a = 2, 16³ box, level 2; wall
/// spacing a/2 → a/4, measured over the sphere's foot: 0.01 a above the nodes 3.1 % → 1.6 % of the
/// sphere's speed, first order, since the accurate local integral used off the wall is not the
/// point rule of the collocation; on the wall between the nodes 3.4 % → 0.47 %). Just off the
/// sphere (0.02 a from its surface, above and below) the flow is the sphere's velocity within 5 %
/// (2.1 %, 2.2 %). A target on a wall node is refused (the point rule is singular there).
#[test]
fn the_flow_of_a_sphere_over_the_wall_vanishes_on_the_wall() {
    use crate::geometry::vec3::{norm, sub};
    let force = [[0.0, 0.0, -1.0]];
    let (mut above, mut between) = (Vec::new(), Vec::new());
    for spacing in [0.5, 0.25] {
        let sys = super::reference::sphere_over_wall(
            16.0,
            16.0,
            2.0,
            spacing,
            2,
            super::coupling::LateralMean::Kept,
        )
        .unwrap();
        let m = sys.mobility(&force, &[[0.0; 3]], &|_| [0.0; 3]).unwrap();
        let u = m.bodies[0].0;
        let speed = u[2].abs();
        let (mut at_nodes, mut mid) = (Vec::new(), Vec::new());
        for i in -4..=4 {
            for j in -4..=4 {
                let (x, y) = (8.0 + 0.25 * i as f64, 8.0 + 0.25 * j as f64);
                if ((x / spacing).round() - x / spacing).abs() < 1e-9
                    && ((y / spacing).round() - y / spacing).abs() < 1e-9
                {
                    at_nodes.push([x, y, 0.01]);
                    mid.push([x + 0.5 * spacing, y + 0.5 * spacing, 0.0]);
                }
            }
        }
        let near = [[8.0, 8.0, 0.98], [8.0, 8.0, 3.02]];
        let targets: Vec<_> = at_nodes.iter().chain(&mid).chain(&near).copied().collect();
        let got = sys
            .velocity_at(&m.density, &force, &[[0.0; 3]], &targets)
            .unwrap();
        let largest = |v: &[[f64; 3]]| v.iter().map(|x| norm(*x)).fold(0.0, f64::max) / speed;
        let (a, rest) = got.split_at(at_nodes.len());
        let (b, c) = rest.split_at(mid.len());
        let off: Vec<f64> = c.iter().map(|v| norm(sub(*v, u)) / speed).collect();
        eprintln!(
            "wall spacing {spacing}: sphere at h/a = 2 sinks at {speed:.4e}; largest flow over it 0.01 a above the nodes {:.2e}, between the nodes {:.2e}; just off the sphere {:.2e}, {:.2e}",
            largest(a), largest(b), off[0], off[1]
        );
        assert!(
            largest(a) < 0.04 && largest(b) < 0.04,
            "{} {}",
            largest(a),
            largest(b)
        );
        assert!(off.iter().all(|&e| e < 0.05), "{off:?}");
        above.push(largest(a));
        between.push(largest(b));
        if spacing == 0.5 {
            let on_node = sys.velocity_at(&m.density, &force, &[[0.0; 3]], &[[8.0, 8.5, 16.0]]);
            assert!(
                matches!(
                    on_node,
                    Err(super::periodic::RigidError::Stokes(
                        crate::stokes::StokesError::Coincident { .. }
                    ))
                ),
                "{on_node:?}"
            );
        }
    }
    assert!(
        above[1] < 0.6 * above[0] && between[1] < 0.5 * between[0],
        "{above:?} {between:?}"
    );
}
