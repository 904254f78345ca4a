//! The channel's single layer against Brenner's (1961) normal-approach drag: a rigid sphere pushed
//! toward the wall, solved as a first-kind single-layer problem S_ch[f] = U on its surface.

use std::sync::Arc;

use super::channel::Channel;
use super::single_layer::moments;
use super::wall::WallOperator;
use crate::geometry::shapes::sphere;
use crate::linalg::gmres;
use crate::stokes::PeriodicBox;

/// λ⊥ = |F_z|/(6π U) and the GMRES iterations for a unit sphere at height `h` over the wall of an
/// L × L × L_z box.
fn single_layer_normal_drag(lat: f64, lz: f64, h: f64, spacing: f64, level: u32) -> (f64, usize) {
    let bx = PeriodicBox::new([lat, lat, lz]).unwrap();
    let wall = Arc::new(WallOperator::new(bx, spacing, 1e-10).unwrap());
    let mesh = sphere(level, 1.0)
        .unwrap()
        .translated([0.5 * lat, 0.5 * lat, h]);
    let channel = Channel::new(wall, 1e-6, mesh.n_vertices()).unwrap();
    let n = mesh.n_vertices();
    let b: Vec<f64> = (0..n).flat_map(|_| [0.0, 0.0, -1.0]).collect();
    let apply = |x: &[f64], y: &mut [f64]| {
        let f: Vec<[f64; 3]> = x.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        let flow = channel.single_layer(&[&mesh], &[&f]).unwrap();
        for (yi, v) in y.chunks_mut(3).zip(&flow.velocities[0]) {
            yi.copy_from_slice(v);
        }
    };
    let (x, its) = gmres(apply, &b, 1e-8, 60, 400).unwrap();
    let f: Vec<[f64; 3]> = x.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let (force, _) = moments(&mesh, &f, [0.0; 3]);
    (force[2].abs() / (6.0 * std::f64::consts::PI), its)
}

/// Brenner's λ⊥ at h/a = 2 (2.1255) and 1.5 (3.2054) within 2 % in the 16³ box where the rigid
/// solver's double layer meets it (level 3); the lateral images of the box add about +0.2 %
/// (`wall_scene_tests`). The error is the wall's resolution: at h/a = 2, wall spacing a/2 → a/4
/// takes it from −0.88 % to −0.24 % (measured: 2.1068, 2.1204; level 4 at a/2 gives 2.1112, so the
/// sphere's mesh is not what limits it); at h/a = 1.5 and a/4, 3.1627 (−1.3 %). 34–40 iterations.
#[test]
fn single_layer_sphere_toward_the_wall_matches_brenner() {
    let mut errors = Vec::new();
    for (h, want, spacing) in [(2.0, 2.1255, 0.5), (2.0, 2.1255, 0.25), (1.5, 3.2054, 0.25)] {
        let (lam, its) = single_layer_normal_drag(16.0, 16.0, h, spacing, 3);
        let e = lam / want - 1.0;
        eprintln!("h/a = {h}, wall spacing {spacing}: single-layer λ⊥ = {lam:.4} (Brenner {want}), error {e:+.2e}, {its} GMRES iterations");
        assert!(e.abs() < 0.02, "h/a = {h}: λ = {lam}");
        errors.push(e.abs());
    }
    assert!(errors[1] < 0.5 * errors[0], "wall refinement: {errors:?}");
}
