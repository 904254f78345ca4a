//! Two equal rigid spheres passing each other in unbounded simple shear u∞ = (γ̇ y, 0, 0) (lengths
//! in their radius a, time in 1/γ̇): the reference problem of rough contact (da Cunha & Hinch,
//! J. Fluid Mech. 309, 1996; [`super::contact`]). Smooth spheres end on the streamline they came
//! from (Stokes flow is reversible and the pair is its own mirror under x → −x with the flow
//! reversed); rough ones whose gap closes to ε_r leave on the one trajectory that passes at gap ε_r
//! where the line of centres is along the gradient, whatever their incoming offset below the one
//! that grazes (docs/collision.md "Rough contact").
//!
//! Each evaluation solves the force- and torque-free mobility problem of the two completed double
//! layers in free space ([`RigidSystem`] with [`Domain::Free`]) at the spheres' current centers,
//! ∓r/2 for the relative position r, in u∞; a held contact adds one solve with the contact's unit
//! force pair in fluid at rest on the same assembly. The meshes translate without turning: a
//! sphere's surface is the same at every rotation, and the unturned icosphere keeps the discrete
//! problem's mirror symmetries (so the smooth pass is reversible on the mesh too, not only in the
//! limit). r advances by Heun's method; a step whose Heun–Euler difference exceeds
//! `tolerance` × min(1, gap), or that closes the gap below half of min(gap, ε_r), is retried at
//! half the step.

use crate::bim::periodic::{Body, Domain, RigidError, RigidSystem};
use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{add, norm, scale, sub, Vec3};
use crate::geometry::{icosphere, GeometryError};

use super::contact::{hold, unit_loads, Closest, Rigid};

/// A pass of two spheres.
#[derive(Debug, Clone, PartialEq)]
pub struct SpherePair {
    /// Icosphere level of both spheres.
    pub level: u32,
    /// The position of sphere 1 relative to sphere 0 at the start, in a.
    pub start: Vec3,
    /// The run stops when the relative x reaches this.
    pub end_x: f64,
    /// Roughness height ε_r, in a; `None`: smooth.
    pub roughness: Option<f64>,
    /// The largest step, in 1/γ̇.
    pub dt_max: f64,
    /// The step's error tolerance, relative to min(1, gap).
    pub tolerance: f64,
    /// Relative residual of each mobility solve.
    pub solve_tolerance: f64,
}

impl SpherePair {
    /// A pass from x = −8 to +8 at the offset (y, z), level 2, steps up to 0.5.
    pub fn new(offset: [f64; 2], roughness: Option<f64>) -> Self {
        SpherePair {
            level: 2,
            start: [-8.0, offset[0], offset[1]],
            end_x: 8.0,
            roughness,
            dt_max: 0.5,
            tolerance: 1e-3,
            solve_tolerance: 1e-8,
        }
    }
}

/// Why a pass stopped before its end.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpherePairError {
    /// A bad parameter.
    #[error("{field}: {reason}")]
    Invalid {
        /// Which one.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// The mesh could not be made.
    #[error("mesh: {0}")]
    Mesh(#[from] GeometryError),
    /// A mobility solve failed.
    #[error("step {step} (t {time:.4}): {source}")]
    Solve {
        /// The step.
        step: usize,
        /// Time at its start.
        time: f64,
        /// The cause.
        source: RigidError,
    },
    /// The step fell below 2⁻²⁰ of the largest without meeting its tolerance.
    #[error("step {step} (t {time:.4}): the step fell to {dt:.3e} at gap {gap:.3e} a")]
    StepTooSmall {
        /// The step.
        step: usize,
        /// Time.
        time: f64,
        /// The step tried.
        dt: f64,
        /// The gap then.
        gap: f64,
    },
    /// The relative motion stalled before the end (no progress in x over the step budget).
    #[error("the pass did not reach x = {end_x} within {steps} steps (x = {x:.4})")]
    NotPassed {
        /// Where it should end.
        end_x: f64,
        /// Steps taken.
        steps: usize,
        /// Where it got to.
        x: f64,
    },
}

/// What a pass did.
#[derive(Debug, Clone, PartialEq)]
pub struct PairReport {
    /// The relative position where its x reached `end_x` (between the last two steps).
    pub end: Vec3,
    /// The smallest gap between the meshes.
    pub min_gap: f64,
    /// Time spent with a contact held.
    pub contact_time: f64,
    /// The largest contact force, in µγ̇a² units.
    pub max_force: f64,
    /// Accepted steps.
    pub steps: usize,
    /// Retried steps.
    pub rejected: usize,
    /// Mobility solves (the contacts' included).
    pub solves: usize,
    /// The relative position after every accepted step, with its time: (t, r).
    pub trajectory: Vec<(f64, Vec3)>,
}

/// One evaluation: the relative velocity, the gap, whether a contact was held and its force.
struct Evaluation {
    velocity: Vec3,
    gap: f64,
    force: f64,
    solves: usize,
}

/// Runs the pass.
///
/// # Errors
/// A bad parameter (named), a failed solve, a step that cannot meet its tolerance, or a pass that
/// does not end within the step budget.
pub fn run(pair: &SpherePair) -> Result<PairReport, SpherePairError> {
    let invalid = |field, reason: &str| SpherePairError::Invalid {
        field,
        reason: reason.to_string(),
    };
    if !(pair.start.iter().all(|x| x.is_finite()) && norm(pair.start) > 2.0) {
        return Err(invalid("start", "must be finite and more than 2 a apart"));
    }
    if !(pair.end_x.is_finite() && pair.end_x > pair.start[0]) {
        return Err(invalid("end_x", "must be finite and beyond the start's x"));
    }
    if let Some(e) = pair.roughness {
        if !(e > 0.0 && e < 1.0) {
            return Err(invalid("roughness", "must lie in (0, 1) a"));
        }
    }
    for (field, x) in [
        ("dt_max", pair.dt_max),
        ("tolerance", pair.tolerance),
        ("solve_tolerance", pair.solve_tolerance),
    ] {
        if !(x > 0.0 && x.is_finite()) {
            return Err(invalid(field, "must be positive and finite"));
        }
    }
    let sphere = icosphere(pair.level)?;
    let (mut t, mut r, mut dt) = (0.0, pair.start, pair.dt_max);
    let mut report = PairReport {
        end: r,
        min_gap: f64::INFINITY,
        contact_time: 0.0,
        max_force: 0.0,
        steps: 0,
        rejected: 0,
        solves: 0,
        trajectory: vec![(0.0, r)],
    };
    let max_steps = 200_000;
    while r[0] < pair.end_x {
        if report.steps >= max_steps {
            return Err(SpherePairError::NotPassed {
                end_x: pair.end_x,
                steps: report.steps,
                x: r[0],
            });
        }
        let step = report.steps;
        let failed = |source| SpherePairError::Solve {
            step,
            time: t,
            source,
        };
        let e1 = evaluate(&sphere, r, pair).map_err(failed)?;
        report.solves += e1.solves;
        report.min_gap = report.min_gap.min(e1.gap);
        loop {
            let mut euler = add(r, scale(dt, e1.velocity));
            // A step that would close the gap past ε_r is cut where Euler's path reaches just
            // inside it, so that the contact's onset (where the closing rate drops to zero) falls
            // at a step's end and not inside one.
            if let Some(eps) = pair.roughness {
                let (g0, g1, target) = (e1.gap, norm(euler) - 2.0, eps * (1.0 - 1e-3));
                if g0 > eps && g1 < target {
                    dt *= (g0 - target) / (g0 - g1);
                    euler = add(r, scale(dt, e1.velocity));
                }
            }
            let e2 = evaluate(&sphere, euler, pair).map_err(failed)?;
            report.solves += e2.solves;
            let heun = add(r, scale(0.5 * dt, add(e1.velocity, e2.velocity)));
            let error = norm(sub(heun, euler));
            let allowed = pair.tolerance * e1.gap.min(1.0);
            let end_gap = norm(heun) - 2.0;
            let floor = 0.5 * pair.roughness.map_or(e1.gap, |e| e.min(e1.gap));
            if error > allowed || end_gap < floor {
                report.rejected += 1;
                dt *= 0.5;
                if dt < pair.dt_max * 2f64.powi(-20) {
                    return Err(SpherePairError::StepTooSmall {
                        step,
                        time: t,
                        dt,
                        gap: e1.gap,
                    });
                }
                continue;
            }
            if e1.force > 0.0 || e2.force > 0.0 {
                report.contact_time += dt;
            }
            report.max_force = report.max_force.max(e1.force).max(e2.force);
            t += dt;
            r = heun;
            report.steps += 1;
            report.trajectory.push((t, r));
            let grow = 0.9 * (allowed / error.max(1e-300)).sqrt();
            dt = (dt * grow.clamp(0.2, 2.0)).min(pair.dt_max);
            break;
        }
    }
    // The position where x reaches end_x, between the last two steps (linear in time).
    if let [.., (_, a), (_, b)] = report.trajectory[..] {
        let w = (pair.end_x - a[0]) / (b[0] - a[0]);
        report.end = add(a, scale(w, sub(b, a)));
    }
    Ok(report)
}

/// The spheres' meshes at relative position `r`, centred on ∓r/2.
fn posed(sphere: &TriMesh, r: Vec3) -> ([Vec3; 2], Vec<TriMesh>) {
    let centers = [scale(-0.5, r), scale(0.5, r)];
    (
        centers,
        centers.iter().map(|c| sphere.translated(*c)).collect(),
    )
}

/// Where the spheres (the exact ones the meshes are inscribed in) are closest at relative position
/// `r`: on the line of centres, |r| − 2 apart. The inscribed meshes are never closer than that.
fn contact_at(r: Vec3) -> Closest {
    let d = norm(r);
    let n = scale(-1.0 / d, r);
    Closest {
        bodies: [0, 1],
        points: [add(scale(-0.5, r), n), sub(scale(0.5, r), n)],
        gap: d - 2.0,
        normal: n,
        shift: [0.0; 3],
    }
}

/// The relative velocity of sphere 1 against sphere 0 at relative position `r`, a held contact
/// included.
fn evaluate(sphere: &TriMesh, r: Vec3, pair: &SpherePair) -> Result<Evaluation, RigidError> {
    let (centers, meshes) = posed(sphere, r);
    let contact = contact_at(r);
    let bodies: Vec<Body> = meshes
        .iter()
        .zip(centers)
        .map(|(m, c)| Body {
            mesh: m.clone(),
            center: c,
        })
        .collect();
    let system = RigidSystem::new(bodies, Domain::Free)?;
    let shear = |x: Vec3| [x[1], 0.0, 0.0];
    let free = system.mobility_from(
        &[[0.0; 3]; 2],
        &[[0.0; 3]; 2],
        &shear,
        None,
        pair.solve_tolerance,
    )?;
    let mut solves = 1;
    let v0: Vec<Rigid> = free.bodies;
    let (v, force) = match pair.roughness {
        Some(eps) if contact.gap <= eps => {
            let (v, held) = hold(&[contact], &centers, &v0, |c| {
                let (f, tq) = unit_loads(c, &centers, 2);
                system
                    .mobility_from(&f, &tq, &|_| [0.0; 3], None, pair.solve_tolerance)
                    .map(|m| m.bodies)
            })?;
            solves += held.solves;
            (v, held.forces[0])
        }
        _ => (v0, 0.0),
    };
    Ok(Evaluation {
        velocity: sub(v[1].0, v[0].0),
        gap: contact.gap,
        force,
        solves,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEVEL: u32 = 1;

    fn pass(level: u32, start: Vec3, roughness: Option<f64>) -> PairReport {
        let mut p = SpherePair::new([start[1], start[2]], roughness);
        p.level = level;
        p.start = start;
        let r = run(&p).unwrap();
        eprintln!(
            "level {level}, start {start:?}, ε_r {roughness:?}: end {:?}, min gap {:.4}, contact {:.2}, force {:.3}, {} steps ({} retried), {} solves",
            r.end, r.min_gap, r.contact_time, r.max_force, r.steps, r.rejected, r.solves
        );
        r
    }

    /// Smooth spheres end on the streamline they started on (the pair's mirror symmetry holds on
    /// the unturned mesh), in the plane of shear and off it.
    #[test]
    fn smooth_spheres_pass_reversibly() {
        for start in [[-8.0, 1.8, 0.0], [-8.0, 0.9, 1.2]] {
            let r = pass(LEVEL, start, None);
            assert!((r.end[1] - start[1]).abs() < 1e-4, "{:?}", r.end);
            assert!((r.end[2] - start[2]).abs() < 1e-4, "{:?}", r.end);
            assert!(r.contact_time == 0.0);
        }
    }

    /// Rough spheres whose gap closes to ε_r all leave on one streamline: that of the smooth pass
    /// through gap ε_r where the line of centres is along the gradient (run forward from there);
    /// a pass that never comes that close is smooth and reversible.
    #[test]
    fn rough_spheres_leave_on_the_grazing_streamline() {
        let eps = 0.1;
        let grazing = pass(LEVEL, [0.0, 2.0 + eps, 0.0], None);
        let y_c = grazing.end[1];
        let ends: Vec<f64> = [0.05, 0.2]
            .iter()
            .map(|&y| pass(LEVEL, [-8.0, y, 0.0], Some(eps)))
            .map(|r| {
                assert!(r.contact_time > 0.0 && r.max_force > 0.0, "{r:?}");
                r.end[1]
            })
            .collect();
        eprintln!("grazing streamline y_c = {y_c:.5}, rough ends {ends:?}");
        for y in &ends {
            assert!((y - y_c).abs() < 0.02 * y_c, "{y} against {y_c}");
        }
        let above = pass(LEVEL, [-8.0, y_c + 0.2, 0.0], Some(eps));
        assert!(above.contact_time == 0.0 && (above.end[1] - (y_c + 0.2)).abs() < 1e-4);
    }

    /// Bad parameters are refused naming the field.
    #[test]
    fn bad_parameters_name_their_field() {
        let mut p = SpherePair::new([0.5, 0.0], Some(0.0));
        assert!(matches!(
            run(&p),
            Err(SpherePairError::Invalid {
                field: "roughness",
                ..
            })
        ));
        p.roughness = None;
        p.start = [-1.0, 0.5, 0.0];
        assert!(matches!(
            run(&p),
            Err(SpherePairError::Invalid { field: "start", .. })
        ));
        p.start = [-8.0, 0.5, 0.0];
        p.end_x = -9.0;
        assert!(matches!(
            run(&p),
            Err(SpherePairError::Invalid { field: "end_x", .. })
        ));
    }
}
