//! The input of `hemoflux bim solve` (docs/bim-spec.md): a domain, a background flow and rigid
//! bodies, each either free (given force and torque) or with prescribed motion (given velocity and
//! angular velocity). Parsed strictly (unknown fields are errors), validated field by field, solved
//! by [`super::periodic::RigidSystem`].

use std::f64::consts::PI;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::coupling::LateralMean;
use super::periodic::{xi_for_box, Body, Domain, RigidSystem};
use super::wall::{cells_along, WallOperator};
use crate::geometry::mesh::TriMesh;
use crate::geometry::shapes::{ellipsoid, platelet, rbc, sphere};
use crate::geometry::vec3::{add, cross, dot, norm, scale, sub, Vec3};
use crate::linalg::Dense;
use crate::stokes::{DirectEwald, EwaldParams, PeriodicBox};

/// Highest icosphere level a body may use (2562 vertices; the dense operator of level 5 would need
/// 7.5 GB).
pub const MAX_LEVEL: u32 = 4;

/// A boundary-integral problem with rigid bodies.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BimSpec {
    /// Periodic box sides (L_x, L_y, L_z) in a; absent for free space.
    #[serde(rename = "box", default)]
    pub periodic_box: Option<[f64; 3]>,
    /// Whether the plane z = 0 of the box is a no-slip wall.
    #[serde(default)]
    pub wall: bool,
    /// Wall node spacing in a (only with `wall`).
    #[serde(default)]
    pub wall_spacing: Option<f64>,
    /// Relative tolerance of the periodic sums. Default 1e-6.
    #[serde(default = "default_tolerance")]
    pub ewald_tolerance: f64,
    /// Background flow. Default none.
    #[serde(default)]
    pub background: Background,
    /// With a wall: `"kept"` (default; the channel, flow rate fixed) or `"excluded"` (no laterally
    /// uniform in-plane flow: a body over an unbounded wall). See [`LateralMean`].
    #[serde(default)]
    pub lateral_mean: LateralMean,
    /// The bodies.
    pub bodies: Vec<BodySpec>,
}

fn default_tolerance() -> f64 {
    1e-6
}

/// Background flow u∞.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Background {
    /// Which flow.
    #[serde(default)]
    pub kind: FlowKind,
    /// Shear rate γ̇ in 1/time unit. Default 1.
    #[serde(default = "one")]
    pub rate: f64,
}

fn one() -> f64 {
    1.0
}

/// The kinds of background flow.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FlowKind {
    /// Fluid at rest.
    #[default]
    None,
    /// Simple shear u∞ = γ̇ z e_x.
    Shear,
    /// Pressure-driven flow between the walls z = 0 and z = L_z, u∞ = γ̇ z(L_z − z)/L_z e_x.
    Poiseuille,
}

/// The shape of a body, in units of a.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Shape {
    /// Sphere.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// Spheroid about the body axis.
    Spheroid {
        /// Equatorial semi-axis.
        equatorial: f64,
        /// Polar semi-axis (along the body axis).
        polar: f64,
    },
    /// General ellipsoid, semi-axes along x, y and the body axis.
    Ellipsoid {
        /// Semi-axes.
        semi_axes: [f64; 3],
    },
    /// The platelet: oblate spheroid 2.8 µm × 0.7 µm, graded mesh.
    Platelet,
    /// A rigid red blood cell of the Evans–Fung rest shape, volume-equivalent radius 1.
    Rbc,
}

/// One body.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BodySpec {
    /// Shape and size.
    pub shape: Shape,
    /// Icosphere level of the mesh, 1..=4. Default 3.
    #[serde(default = "default_level")]
    pub level: u32,
    /// Centre, in a.
    pub center: [f64; 3],
    /// Direction of the body's symmetry axis (its local z). Default e_z.
    #[serde(default = "ez")]
    pub axis: [f64; 3],
    /// Force on the body (free body). Default zero.
    #[serde(default)]
    pub force: Option<[f64; 3]>,
    /// Torque about the centre (free body). Default zero.
    #[serde(default)]
    pub torque: Option<[f64; 3]>,
    /// Prescribed velocity (with `angular_velocity`: a resistance problem).
    #[serde(default)]
    pub velocity: Option<[f64; 3]>,
    /// Prescribed angular velocity.
    #[serde(default)]
    pub angular_velocity: Option<[f64; 3]>,
}

fn default_level() -> u32 {
    3
}

fn ez() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// A field of the spec and what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct SpecError {
    /// Path of the field, e.g. `bodies[1].level`.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

fn bad(field: impl Into<String>, message: impl Into<String>) -> SpecError {
    SpecError {
        field: field.into(),
        message: message.into(),
    }
}

/// Per-body result: the force and torque the body exerts on the fluid, and its motion.
#[derive(Debug, Clone, Serialize)]
pub struct BodyResult {
    /// Force (given, or computed for a prescribed motion).
    pub force: Vec3,
    /// Torque about the centre.
    pub torque: Vec3,
    /// Velocity of the centre.
    pub velocity: Vec3,
    /// Angular velocity.
    pub angular_velocity: Vec3,
}

/// The solution of a [`BimSpec`].
#[derive(Debug, Clone, Serialize)]
pub struct BimReport {
    /// One entry per body, in order.
    pub bodies: Vec<BodyResult>,
    /// Scalar unknowns (3 per vertex).
    pub unknowns: usize,
    /// Mobility solves done.
    pub solves: usize,
    /// GMRES iterations over all solves.
    pub iterations: usize,
    /// Wall-clock seconds: assembly and solves.
    pub seconds: f64,
}

impl BimSpec {
    /// Parses JSON, naming the field of the first error.
    ///
    /// # Errors
    /// Malformed JSON, an unknown field, a wrong type, or any check of [`BimSpec::validate`].
    pub fn from_json(text: &str) -> Result<Self, SpecError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let spec: BimSpec = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            bad(
                if path == "." { "spec".into() } else { path },
                e.inner().to_string(),
            )
        })?;
        spec.validate()?;
        Ok(spec)
    }

    /// Checks every field; the first failure names its field.
    ///
    /// # Errors
    /// A non-positive box side or tolerance, a wall without a box or a fitting spacing, a background
    /// flow the domain cannot carry, no bodies, a level out of range, a bad size, axis or centre, a
    /// body that mixes given forces with a prescribed motion, bodies that overlap or cross the wall.
    pub fn validate(&self) -> Result<(), SpecError> {
        self.validated_meshes().map(|_| ())
    }

    /// [`BimSpec::validate`], returning the bodies' meshes it builds for the geometric checks.
    fn validated_meshes(&self) -> Result<Vec<TriMesh>, SpecError> {
        self.check_domain()?;
        if self.bodies.is_empty() {
            return Err(bad("bodies", "at least one body is needed"));
        }
        for (k, b) in self.bodies.iter().enumerate() {
            self.check_body(k, b)?;
        }
        let meshes = self.meshes()?;
        self.check_placement(&meshes)?;
        Ok(meshes)
    }

    /// The box, the sums' tolerance, the wall and the background flow.
    fn check_domain(&self) -> Result<(), SpecError> {
        if let Some(l) = self.periodic_box {
            for (i, v) in l.iter().enumerate() {
                if !(v.is_finite() && *v > 0.0) {
                    return Err(bad(
                        format!("box[{i}]"),
                        format!("must be positive, got {v}"),
                    ));
                }
            }
        }
        if !(self.ewald_tolerance > 1e-14 && self.ewald_tolerance < 1e-2) {
            return Err(bad(
                "ewald_tolerance",
                format!("must lie in (1e-14, 1e-2), got {}", self.ewald_tolerance),
            ));
        }
        match (self.wall, self.wall_spacing, self.periodic_box) {
            (true, _, None) => return Err(bad("wall", "a wall needs a periodic box")),
            (true, None, _) => return Err(bad("wall_spacing", "required with \"wall\": true")),
            (true, Some(h), Some(l)) => {
                if cells_along(l[0], h).is_none() || cells_along(l[1], h).is_none() {
                    return Err(bad(
                        "wall_spacing",
                        format!(
                            "{h} must be positive and divide Lx = {} and Ly = {} into whole cells",
                            l[0], l[1]
                        ),
                    ));
                }
            }
            (false, Some(_), _) => {
                return Err(bad("wall_spacing", "only meaningful with \"wall\": true"))
            }
            (false, None, _) => {}
        }
        if !self.background.rate.is_finite() {
            return Err(bad("background.rate", "must be finite"));
        }
        match (self.background.kind, self.periodic_box, self.wall) {
            (FlowKind::Shear, Some(_), false) => {
                return Err(bad(
                    "background.kind",
                    "simple shear is not periodic: in a box it needs the wall",
                ))
            }
            (FlowKind::Poiseuille, _, false) => {
                return Err(bad("background.kind", "Poiseuille flow needs the walls"))
            }
            _ => {}
        }
        Ok(())
    }

    /// Body `k`'s level, size, position, axis and loads or motion.
    fn check_body(&self, k: usize, b: &BodySpec) -> Result<(), SpecError> {
        let f = |name: &str| format!("bodies[{k}].{name}");
        if !(1..=MAX_LEVEL).contains(&b.level) {
            return Err(bad(
                f("level"),
                format!("must lie in 1..={MAX_LEVEL}, got {}", b.level),
            ));
        }
        let sizes: Vec<(String, f64)> = match b.shape {
            Shape::Sphere { radius } => vec![(f("shape.radius"), radius)],
            Shape::Spheroid { equatorial, polar } => vec![
                (f("shape.equatorial"), equatorial),
                (f("shape.polar"), polar),
            ],
            Shape::Ellipsoid { semi_axes } => (0..3)
                .map(|i| (f(&format!("shape.semi_axes[{i}]")), semi_axes[i]))
                .collect(),
            Shape::Platelet | Shape::Rbc => Vec::new(),
        };
        for (name, v) in sizes {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, format!("must be positive, got {v}")));
            }
        }
        if b.center.iter().any(|c| !c.is_finite()) {
            return Err(bad(f("center"), "must be finite"));
        }
        if let Some(l) = self.periodic_box {
            for (i, (c, li)) in b.center.iter().zip(l).enumerate() {
                if !(0.0..li).contains(c) {
                    return Err(bad(
                        format!("bodies[{k}].center[{i}]"),
                        format!("must lie in [0, {li}), got {c}"),
                    ));
                }
            }
        }
        if !(norm(b.axis) > 0.0 && b.axis.iter().all(|c| c.is_finite())) {
            return Err(bad(f("axis"), "must be a finite nonzero vector"));
        }
        let given = b.force.is_some() || b.torque.is_some();
        let prescribed = b.velocity.is_some() || b.angular_velocity.is_some();
        if given && prescribed {
            return Err(bad(
                f(if b.velocity.is_some() {
                    "velocity"
                } else {
                    "angular_velocity"
                }),
                "a body has either force and torque or a prescribed motion, not both",
            ));
        }
        if prescribed && (b.velocity.is_none() || b.angular_velocity.is_none()) {
            return Err(bad(
                f(if b.velocity.is_none() {
                    "velocity"
                } else {
                    "angular_velocity"
                }),
                "a prescribed motion needs both velocity and angular_velocity",
            ));
        }
        for (name, v) in [
            ("force", b.force),
            ("torque", b.torque),
            ("velocity", b.velocity),
            ("angular_velocity", b.angular_velocity),
        ] {
            if v.is_some_and(|v| v.iter().any(|c| !c.is_finite())) {
                return Err(bad(f(name), "must be finite"));
            }
        }
        Ok(())
    }

    /// The bodies' meshes clear of the wall, of their own periodic images and of each other.
    fn check_placement(&self, meshes: &[TriMesh]) -> Result<(), SpecError> {
        if let (true, Some(l)) = (self.wall, self.periodic_box) {
            for (k, m) in meshes.iter().enumerate() {
                if m.vertices().iter().any(|x| x[2] <= 0.0 || x[2] >= l[2]) {
                    return Err(bad(
                        format!("bodies[{k}].center"),
                        format!("body {k} crosses the wall z = 0 ≡ {}", l[2]),
                    ));
                }
            }
        }
        if let Some(l) = self.periodic_box {
            for (k, m) in meshes.iter().enumerate() {
                if overlaps_own_image(m, l) {
                    return Err(bad(
                        format!("bodies[{k}].center"),
                        format!(
                            "body {k} overlaps its own periodic image: its extent {:.4} × {:.4} × {:.4} does not fit the box {} × {} × {}",
                            m.extent(0),
                            m.extent(1),
                            m.extent(2),
                            l[0],
                            l[1],
                            l[2]
                        ),
                    ));
                }
            }
        }
        for a in 0..meshes.len() {
            for b in 0..a {
                if let Some(why) = overlap(&meshes[a], &meshes[b], self.periodic_box) {
                    return Err(bad(
                        format!("bodies[{a}].center"),
                        format!("body {a} {why} body {b}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The bodies' meshes at their positions.
    fn meshes(&self) -> Result<Vec<TriMesh>, SpecError> {
        self.bodies
            .iter()
            .enumerate()
            .map(|(k, b)| {
                let mesh = match b.shape {
                    Shape::Sphere { radius } => sphere(b.level, radius),
                    Shape::Spheroid { equatorial, polar } => {
                        ellipsoid(b.level, equatorial, equatorial, polar)
                    }
                    Shape::Ellipsoid {
                        semi_axes: [x, y, z],
                    } => ellipsoid(b.level, x, y, z),
                    Shape::Platelet => platelet(b.level),
                    Shape::Rbc => rbc(b.level),
                }
                .map_err(|e| bad(format!("bodies[{k}].shape"), e.to_string()))?;
                let r = rotation_to(b.axis);
                mesh.mapped(|x| add(b.center, apply(&r, x)))
                    .map_err(|e| bad(format!("bodies[{k}].axis"), e.to_string()))
            })
            .collect()
    }

    /// The rigid system of the bodies at their meshes, in free space, a box, or a box with the wall.
    fn system(&self, meshes: Vec<TriMesh>) -> Result<RigidSystem, SpecError> {
        let bodies: Vec<Body> = meshes
            .into_iter()
            .zip(&self.bodies)
            .map(|(mesh, b)| Body {
                mesh,
                center: b.center,
            })
            .collect();
        let system = match self.periodic_box {
            None => RigidSystem::new(bodies, Domain::Free),
            Some(l) => {
                let solve_err = |e: crate::stokes::StokesError| bad("box", e.to_string());
                let bx = PeriodicBox::new(l).map_err(solve_err)?;
                let xi = xi_for_box(bx.volume());
                let params = EwaldParams::from_tolerance(self.ewald_tolerance, xi)
                    .map_err(|e| bad("ewald_tolerance", e.to_string()))?;
                let ewald = DirectEwald::new(bx, params).map_err(solve_err)?;
                match (self.wall, self.wall_spacing) {
                    (true, Some(h)) => {
                        let wall = WallOperator::new(bx, h, 1e-10)
                            .map_err(|e| bad("wall_spacing", e.to_string()))?;
                        RigidSystem::with_wall(
                            bodies,
                            ewald,
                            std::sync::Arc::new(wall),
                            self.lateral_mean,
                        )
                    }
                    _ => RigidSystem::new(bodies, Domain::Periodic(ewald)),
                }
            }
        }
        .map_err(|e| bad("solve", e.to_string()))?;
        Ok(system)
    }

    /// Solves the problem: one mobility solve for the free bodies in the background flow, and six
    /// per body with a prescribed motion (its columns of the mobility), then the block system that
    /// mixes the two.
    ///
    /// # Errors
    /// Invalid fields, or a solve that fails (named "solve").
    pub fn solve(&self) -> Result<BimReport, SpecError> {
        let meshes = self.validated_meshes()?;
        let t0 = Instant::now();
        let system = self.system(meshes)?;
        let n = self.bodies.len();
        let rate = self.background.rate;
        let kind = self.background.kind;
        let lz = self.periodic_box.map_or(1.0, |l| l[2]);
        // In the channel z ∈ (0, L_z) between the wall's two faces; shear is the Couette flow whose
        // upper face moves at γ̇ L_z, so that the perturbation vanishes on both.
        let background = move |x: Vec3| match kind {
            FlowKind::Shear => [rate * x[2], 0.0, 0.0],
            FlowKind::Poiseuille => [rate * x[2] * (lz - x[2]) / lz, 0.0, 0.0],
            FlowKind::None => [0.0; 3],
        };
        let mut solves = 0;
        let mut iterations = 0;
        let mut run = |forces: &[Vec3], torques: &[Vec3], bg: &dyn Fn(Vec3) -> Vec3| {
            solves += 1;
            let m = system
                .mobility(forces, torques, bg)
                .map_err(|e| bad("solve", e.to_string()))?;
            iterations += m.iterations;
            Ok::<_, SpecError>(m.bodies)
        };
        let free: Vec<bool> = self.bodies.iter().map(|b| b.velocity.is_none()).collect();
        let mut forces: Vec<Vec3> = self
            .bodies
            .iter()
            .map(|b| b.force.unwrap_or([0.0; 3]))
            .collect();
        let mut torques: Vec<Vec3> = self
            .bodies
            .iter()
            .map(|b| b.torque.unwrap_or([0.0; 3]))
            .collect();
        let base = run(&forces, &torques, &background)?;
        let prescribed: Vec<usize> = (0..n).filter(|&k| !free[k]).collect();
        let mut motion = base.clone();
        if !prescribed.is_empty() {
            // Columns of the mobility for the unit forces and torques of each prescribed body.
            let mut columns: Vec<Vec<(Vec3, Vec3)>> = Vec::new();
            for &k in &prescribed {
                for c in 0..6 {
                    let mut f = vec![[0.0; 3]; n];
                    let mut t = vec![[0.0; 3]; n];
                    if c < 3 {
                        f[k][c] = 1.0;
                    } else {
                        t[k][c - 3] = 1.0;
                    }
                    columns.push(run(&f, &t, &|_| [0.0; 3])?);
                }
            }
            let m = 6 * prescribed.len();
            let mut a = Dense::zeros(m, m);
            let mut rhs = vec![0.0; m];
            for (pi, &k) in prescribed.iter().enumerate() {
                let b = &self.bodies[k];
                let want = [
                    b.velocity.unwrap_or([0.0; 3]),
                    b.angular_velocity.unwrap_or([0.0; 3]),
                ];
                for r in 0..6 {
                    let (got, w) = (&base[k], &want[r / 3]);
                    rhs[6 * pi + r] = w[r % 3] - if r < 3 { got.0[r] } else { got.1[r - 3] };
                    for (col, column) in columns.iter().enumerate() {
                        let (u, o) = column[k];
                        a[(6 * pi + r, col)] = if r < 3 { u[r] } else { o[r - 3] };
                    }
                }
            }
            let ft = a
                .solve(&rhs)
                .ok_or_else(|| bad("solve", "the mobility of the prescribed bodies is singular"))?;
            for (pi, &k) in prescribed.iter().enumerate() {
                forces[k] = [ft[6 * pi], ft[6 * pi + 1], ft[6 * pi + 2]];
                torques[k] = [ft[6 * pi + 3], ft[6 * pi + 4], ft[6 * pi + 5]];
            }
            for k in 0..n {
                let mut u = base[k].0;
                let mut o = base[k].1;
                for (col, column) in columns.iter().enumerate() {
                    for d in 0..3 {
                        u[d] += ft[col] * column[k].0[d];
                        o[d] += ft[col] * column[k].1[d];
                    }
                }
                motion[k] = (u, o);
            }
        }
        let bodies = (0..n)
            .map(|k| BodyResult {
                force: forces[k],
                torque: torques[k],
                velocity: motion[k].0,
                angular_velocity: motion[k].1,
            })
            .collect();
        Ok(BimReport {
            bodies,
            unknowns: 3 * system.n_vertices(),
            solves,
            iterations,
            seconds: t0.elapsed().as_secs_f64(),
        })
    }
}

/// The rotation taking e_z to the unit vector along `axis` (shortest arc; a half turn about e_x for
/// −e_z).
fn rotation_to(axis: Vec3) -> [[f64; 3]; 3] {
    let a = scale(1.0 / norm(axis), axis);
    let z = [0.0, 0.0, 1.0];
    let c = dot(z, a);
    if c < -1.0 + 1e-12 {
        return [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
    }
    let v = cross(z, a);
    let k = 1.0 / (1.0 + c);
    // Rodrigues: R = I + [v]× + [v]×² /(1 + c).
    let vx = [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]];
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let vx2: f64 = (0..3).map(|m| vx[i][m] * vx[m][j]).sum();
            f64::from(u8::from(i == j)) + vx[i][j] + k * vx2
        })
    })
}

fn apply(r: &[[f64; 3]; 3], x: Vec3) -> Vec3 {
    std::array::from_fn(|i| dot(r[i], x))
}

/// Whether two closed meshes overlap (a vertex of one inside the other, by the solid angle its
/// triangles subtend; Van Oosterom & Strackee 1983), trying the periodic images in a box.
fn overlap(a: &TriMesh, b: &TriMesh, periodic: Option<[f64; 3]>) -> Option<&'static str> {
    let shifts: Vec<Vec3> = match periodic {
        None => vec![[0.0; 3]],
        Some(l) => (0..27)
            .map(|m| {
                let n = [m / 9, (m / 3) % 3, m % 3].map(|v| v as f64 - 1.0);
                [n[0] * l[0], n[1] * l[1], n[2] * l[2]]
            })
            .collect(),
    };
    for s in shifts {
        if std::ptr::eq(a, b) && s == [0.0; 3] {
            continue;
        }
        for (p, q) in [(a, b), (b, a)] {
            for x in p.vertices() {
                if winding(q, add(*x, s)) > 0.5 {
                    return Some(if s == [0.0; 3] {
                        "overlaps"
                    } else {
                        "overlaps a periodic image of"
                    });
                }
            }
        }
    }
    None
}

/// Whether a closed mesh overlaps one of its own periodic images in the box `l` (a vertex of an
/// image inside it): a body wider than a box side does.
fn overlaps_own_image(m: &TriMesh, l: [f64; 3]) -> bool {
    // Narrower than every side, the body and each image are apart along some axis.
    (0..3).any(|k| m.extent(k) >= l[k]) && overlap(m, m, Some(l)).is_some()
}

/// The winding number of a closed mesh about x: 1 inside, 0 outside.
fn winding(mesh: &TriMesh, x: Vec3) -> f64 {
    let mut omega = 0.0;
    for t in 0..mesh.n_triangles() {
        let [p, q, r] = mesh.triangle_vertices(t).map(|v| sub(v, x));
        let (lp, lq, lr) = (norm(p), norm(q), norm(r));
        let num = dot(p, cross(q, r));
        let den = lp * lq * lr + dot(p, q) * lr + dot(q, r) * lp + dot(r, p) * lq;
        omega += 2.0 * num.atan2(den);
    }
    omega / (4.0 * PI)
}
