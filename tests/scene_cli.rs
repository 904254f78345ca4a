//! `hemoflux run lift` and `hemoflux run collision` end to end: the real binary runs a short draft
//! lift and a quick draft cell–cell collision in the walled channel and writes trajectory and summary
//! together; bad input is refused with exit code 2 and one line naming the field, and leaves no
//! output directory behind.

use std::process::{Command, Output};

fn run(line: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hemoflux"))
        .args(line.split_whitespace())
        .output()
        .expect("hemoflux runs")
}

/// A draft lift released at z0 = 2 rises over its first four t* units, with area and volume kept,
/// and both files appear.
#[test]
fn a_short_draft_lift_rises_and_writes_its_trajectory() {
    let dir = std::env::temp_dir().join(format!("hemoflux-lift-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let o = run(&format!(
        "run lift --lz 12 --ca 1 --z0 2 --fidelity draft --t-star-max 4 --json --out {}",
        dir.display()
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let z = v["z_final"].as_f64().unwrap();
    let (da, dv) = (
        v["area_drift"].as_f64().unwrap(),
        v["volume_drift"].as_f64().unwrap(),
    );
    eprintln!(
        "z_final {z:.4}, area drift {da:.2e}, volume drift {dv:.2e}, {} steps",
        v["steps"]
    );
    assert!(z > 2.02, "the cell rises: {z}");
    assert!(da < 5e-3 && dv < 1e-6, "drifts {da} {dv}");
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert!(csv.starts_with("t,t_star,z,gap,area_change,volume_change,extent_y,extent_z\n"));
    assert!(csv.lines().count() > 10);
    // Released with its symmetry axis along the vorticity: at first the cell is as thin in y as
    // the rest shape (0.91 a) and as tall in z as its diameter (2.77 a).
    let first: Vec<f64> = csv
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    assert!(
        (0.85..0.95).contains(&first[6]) && (2.7..2.8).contains(&first[7]),
        "extents at release: {first:?}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], v["steps"]);
    assert!(summary.get("trajectory").is_none());
    // lift.svg draws the trajectory (one point per sample) under the run's title.
    let svg = std::fs::read_to_string(dir.join("lift.svg")).unwrap();
    assert!(
        svg.contains("hemoflux run lift") && svg.contains("<polyline"),
        "{svg}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `hemoflux compare-lifts` reads two short draft lifts (Ca = 1 and 2, t* ≤ 1) back from their
/// directories: the rise it reports at each station is the runs' own trajectory interpolated there,
/// the spread is (largest − smallest) over the mean, lifts.svg draws both runs and the law, and a
/// directory without the run's inputs, or a single run, is refused with exit code 2.
#[test]
fn compare_lifts_reads_runs_back_and_reports_the_spread_of_their_rise() {
    let base = std::env::temp_dir().join(format!("hemoflux-compare-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let dirs: Vec<_> = ["1", "2"]
        .iter()
        .map(|ca| base.join(format!("ca{ca}")))
        .collect();
    for (ca, dir) in ["1", "2"].iter().zip(&dirs) {
        let o = run(&format!(
            "run lift --lz 12 --ca {ca} --z0 2 --fidelity draft --t-star-max 1 --out {}",
            dir.display()
        ));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary["inputs"]["ca"].as_f64(), ca.parse().ok());
        assert_eq!(summary["inputs"]["orientation"], "vorticity");
    }
    let plot = base.join("plot");
    let o = run(&format!(
        "compare-lifts {} {} --every 0.25 --law 0.069,1.3 --json --out {}",
        dirs[0].display(),
        dirs[1].display(),
        plot.display()
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let stations = v["stations"].as_array().unwrap();
    assert_eq!(stations.len(), 4, "{v}");
    // Each run's rise at t* = 0.5 from its own samples, interpolated linearly.
    let rise_at = |dir: &std::path::Path, t: f64| {
        let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
        let rows: Vec<(f64, f64)> = csv
            .lines()
            .skip(1)
            .map(|l| {
                let c: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
                (c[1], c[2])
            })
            .collect();
        let k = rows.iter().position(|r| r.0 >= t).unwrap();
        let ((t0, z0), (t1, z1)) = (rows[k - 1], rows[k]);
        z0 + (z1 - z0) * (t - t0) / (t1 - t0) - rows[0].1
    };
    let s = &stations[1];
    assert_eq!(s["t_star"], 0.5);
    let expected = [rise_at(&dirs[0], 0.5), rise_at(&dirs[1], 0.5)];
    for (k, e) in expected.iter().enumerate() {
        let got = s["rise"][k].as_f64().unwrap();
        assert!((got - e).abs() < 1e-12, "run {k}: {got} against {e}");
    }
    let mean = 0.5 * (expected[0] + expected[1]);
    assert!(mean > 0.0, "both cells rise");
    let spread = (expected[0] - expected[1]).abs() / mean;
    assert!((s["spread"].as_f64().unwrap() - spread).abs() < 1e-9);
    let svg = std::fs::read_to_string(plot.join("lifts.svg")).unwrap();
    assert!(svg.starts_with("<svg"));
    assert_eq!(svg.matches("<polyline").count(), 3, "two runs and the law");
    assert_eq!(
        svg.matches("stroke-dasharray").count(),
        1,
        "the law is dashed"
    );
    // Refusals: one run only; a directory whose summary has no inputs.
    let o = run(&format!("compare-lifts {}", dirs[0].display()));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("dirs"));
    let summary = dirs[1].join("summary.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("inputs");
    std::fs::write(&summary, v.to_string()).unwrap();
    let o = run(&format!(
        "compare-lifts {} {}",
        dirs[0].display(),
        dirs[1].display()
    ));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("inputs") && err.contains("summary.json"),
        "{err}"
    );
    std::fs::remove_dir_all(&base).unwrap();
}

#[test]
fn run_lift_refuses_bad_input_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("hemoflux-lift-bad-{}", std::process::id()));
    for (args, field) in [
        ("--lz 12 --ca 1 --z0 1.2", "z0"),
        ("--lz 12 --ca=-1 --z0 2", "ca"),
        ("--lz NaN --ca 1 --z0 2", "lz"),
        ("--lz 12 --ca 1 --z0 2 --fidelity rough", "fidelity"),
        (
            "--lz 12 --ca 1 --z0 2 --orientation sideways",
            "orientation",
        ),
        ("--lz 12 --ca 1 --z0 2 --wall-spacing 0.3", "wall_spacing"),
        ("--lz 12 --ca 1 --z0 2 --dt 0", "dt"),
        ("--lz 12 --ca 1 --z0 2 --bending spline", "bending"),
    ] {
        let o = run(&format!("run lift {args} --out {}", dir.display()));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(field), "{args:?} should name {field}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(!dir.exists(), "{args:?} left output behind");
    }
}

/// A draft cell–cell collision with the bodies far apart in height (δz = 2.5, so they pass in about
/// six time units): the cells pass and separate with area and volume kept and without touching, the
/// start is interaction-free, the near-center body is pushed up and the near-wall one, next to the
/// wall, much less (docs/collision.md), and the files appear.
#[test]
fn a_quick_draft_cell_cell_collision_passes_and_reports_both_displacements() {
    let dir = std::env::temp_dir().join(format!("hemoflux-collision-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let o = run(&format!(
        "run collision --pair cc --lz 12 --ca 1 --z0 4 --dy 0 --dz 2.5 --dx 4 --dx-end 4 --fidelity draft --json --out {}",
        dir.display()
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {}", v[k]));
    let (dc, dw) = (f("delta_near_center"), f("delta_near_wall"));
    eprintln!(
        "Δ {dc:.4} / {dw:.4}, z {:.4} / {:.4} (lift alone {:.4} / {:.4}), t {:.2}, {} steps, gap {:.3}, area {:.2e}, start {:.1e}",
        f("z_final_near_center"), f("z_final_near_wall"), f("z_lift_near_center"), f("z_lift_near_wall"),
        f("t_final"), v["steps"], f("min_gap"), f("area_drift"), f("start_interaction")
    );
    assert_eq!(v["simulated"], true);
    let last = v["trajectory"].as_array().unwrap().last().unwrap().clone();
    assert!(
        last["separation"].as_f64().unwrap() >= 4.0,
        "the bodies passed: {last}"
    );
    assert!(f("area_drift") < 5e-3 && f("volume_drift") < 1e-6);
    assert!(f("min_gap") > 0.3, "the bodies stay apart");
    // The seed's signs and order: each body pushed away from the other, the near-wall one less.
    assert!(dc > 0.0 && dw > -1e-3 && dw < dc, "Δ {dc} {dw}");
    assert!(
        f("start_interaction") * f("t_final") < 0.1 * dc.abs().max(dw.abs()),
        "the start's interaction over the run is small beside Δ"
    );
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert!(csv.starts_with(
        "t,separation,z_near_center,z_near_wall,dy,gap,delta_near_center,delta_near_wall,extent_y_near_center,extent_y_near_wall,extent_z_near_center,extent_z_near_wall\n"
    ));
    // The last sample's Δ is the reported one; the first is zero (both start where their lone
    // references do).
    let traj = v["trajectory"].as_array().unwrap();
    assert_eq!(
        traj.last().unwrap()["delta_near_center"],
        v["delta_near_center"]
    );
    assert_eq!(traj[0]["delta_near_center"], 0.0);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["delta_near_wall"], v["delta_near_wall"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A pass that has not separated to δx_end by its time limit is an outcome, not a failure (coarse:
/// level 1, wall spacing 1, the plumbing, not the numbers): stopped before the bodies cross, Δ = 0
/// by rule; stopped after they cross, Δ is each body's displacement at the stop by the protocol's
/// definition (its height against its lone reference then) and the late change is its change since
/// the first sample at or past the crossing. A time limit that is not a positive number is refused.
#[test]
fn a_pass_stopped_by_its_time_limit_is_the_outcome_not_passed() {
    let base = "run collision --pair cc --lz 12 --ca 1 --z0 4 --dy 0 --dz 2.5 --dx 4 --dx-end 4 --fidelity draft --level 1 --wall-spacing 1 --json";
    // δu₀ = u(4) − u(1.5) = 1.354: s = −4 + 1.354 t before the bodies interact.
    for (limit, crossed) in [(1.0, false), (4.5, true)] {
        let o = run(&format!("{base} --time-limit {limit}"));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {}", v[k]));
        let outcome = &v["outcome"];
        eprintln!(
            "limit {limit}: {outcome}, Δ {:.4} / {:.4}, late {}",
            f("delta_near_center"),
            f("delta_near_wall"),
            v["delta_change_late"]
        );
        assert_eq!(outcome["kind"], "not_passed", "{outcome}");
        let (time, s) = (
            outcome["time"].as_f64().unwrap(),
            outcome["separation"].as_f64().unwrap(),
        );
        assert!(time >= limit && time < limit + 0.5, "stopped at {time}");
        assert_eq!(outcome["target"], 4.0);
        assert_eq!(s >= 0.0, crossed, "separation {s}");
        let traj = v["trajectory"].as_array().unwrap();
        let at = |p: &serde_json::Value, k: &str| p[k].as_f64().unwrap();
        let last = traj.last().unwrap();
        assert!((at(last, "t") - time).abs() < 1e-9 && (at(last, "separation") - s).abs() < 1e-9);
        let late = v["delta_change_late"].as_array().unwrap();
        for (k, key) in ["delta_near_center", "delta_near_wall"].iter().enumerate() {
            let late = late[k].as_f64().unwrap();
            if crossed {
                assert_eq!(v[key], last[key], "{key}: the stop's Δ");
                let first = traj.iter().find(|p| at(p, "separation") >= 0.0).unwrap();
                assert!(
                    (late - (at(last, key) - at(first, key))).abs() < 1e-12,
                    "{key}: {late}"
                );
            } else {
                assert_eq!((f(key), late), (0.0, 0.0), "{key}: zero by rule");
            }
        }
    }
    for bad in ["0", "-3", "inf"] {
        let o = run(&format!("{base} --time-limit={bad}"));
        assert_eq!(o.status.code(), Some(2), "{bad}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("time_limit"), "{bad}: {err}");
    }
}

/// A cell pair followed past δx_end, each cell alone (coarse: level 1, wall spacing 1; the
/// plumbing, docs/collision.md "Continuing a pass" has the draft numbers): the run goes on past
/// the separation's end on quarter-unit samples, stops early only when settled, and reports as Δ
/// the mean of the samples from δx_end on and as its late change how far that mean moved since
/// the mean over the first half of them.
#[test]
fn a_continued_cell_pair_reports_the_time_mean_of_its_displacement() {
    let (budget, window) = (6.0, 2.0);
    let o = run(&format!(
        "run collision --pair cc --lz 12 --ca 1 --z0 4 --dy 0 --dz 2.5 --dx 4 --dx-end 4 --fidelity draft --level 1 --wall-spacing 1 --settle-time {budget} --settle-window {window} --json"
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {}", v[k]));
    let traj = v["trajectory"].as_array().unwrap();
    let at = |p: &serde_json::Value, k: &str| p[k].as_f64().unwrap();
    let continued = f("continued");
    let t_end = f("t_final");
    eprintln!(
        "continued {continued:.2} of {budget}, outcome {}, Δ {:.4} / {:.4}, late {}",
        v["outcome"],
        f("delta_near_center"),
        f("delta_near_wall"),
        v["delta_change_late"]
    );
    assert!(
        continued >= window - 1e-9 && continued <= budget + 1e-9,
        "{continued}"
    );
    let separated = t_end - continued;
    let after: Vec<_> = traj
        .iter()
        .filter(|p| at(p, "t") >= separated - 1e-9)
        .collect();
    assert_eq!(
        after.len(),
        (continued / 0.25).round() as usize + 1,
        "quarter-unit samples"
    );
    assert!(at(after[0], "separation") >= 4.0 - 1e-9);
    assert!((at(after[after.len() - 1], "t") - t_end).abs() < 1e-9);
    assert!(
        at(after[after.len() - 1], "separation") > at(after[0], "separation") + 0.1,
        "the cells alone still move apart with the flow"
    );
    let mean = |part: &[&serde_json::Value], key: &str| {
        part.iter().map(|p| at(p, key)).sum::<f64>() / part.len() as f64
    };
    let late = v["delta_change_late"].as_array().unwrap();
    let half = &after[..after.len().div_ceil(2)];
    for (k, key) in ["delta_near_center", "delta_near_wall"].iter().enumerate() {
        let m = mean(&after, key);
        assert!((f(key) - m).abs() < 1e-12, "{key}: {} against {m}", f(key));
        let change = m - mean(half, key);
        assert!(
            (late[k].as_f64().unwrap() - change).abs() < 1e-12,
            "{key}: {change}"
        );
    }
    let within = |d: f64, l: f64| l.abs() <= 0.01f64.max(0.1 * d.abs());
    let settled = within(f("delta_near_center"), late[0].as_f64().unwrap())
        && within(f("delta_near_wall"), late[1].as_f64().unwrap());
    assert_eq!(
        v["outcome"]["kind"] == "settled",
        settled,
        "{}",
        v["outcome"]
    );
    if continued < budget - 1e-9 {
        assert!(settled, "a continued pass stops early only when settled");
    }
    assert!(f("area_drift") < 5e-3 && f("volume_drift") < 1e-6);
}

/// Two platelets pass through the whole pipeline on a coarse mesh (level 1, wall spacing 1: the
/// plumbing, not the numbers; docs/collision.md has the draft ones): rigid bodies keep their shape
/// to rounding, the lone platelets subtracted barely move (no lift), and Δ is each body's height
/// against its lone reference.
#[test]
fn a_coarse_platelet_platelet_collision_passes_with_rigid_bodies_and_lone_references() {
    let o = run(
        "run collision --pair pp --lz 12 --ca 1 --z0 4.5 --dy 0 --dz 2 --dx 4 --dx-end 4 --fidelity draft --level 1 --wall-spacing 1 --json",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {}", v[k]));
    eprintln!(
        "Δ {:.4} / {:.4}, z {:.4} / {:.4} (alone {:.4} / {:.4}), t {:.2}, {} steps, gap {:.3}",
        f("delta_near_center"),
        f("delta_near_wall"),
        f("z_final_near_center"),
        f("z_final_near_wall"),
        f("z_lift_near_center"),
        f("z_lift_near_wall"),
        f("t_final"),
        v["steps"],
        f("min_gap")
    );
    assert_eq!(
        (v["pair"].as_str(), v["simulated"].as_bool()),
        (Some("pp"), Some(true))
    );
    let traj = v["trajectory"].as_array().unwrap();
    assert!(traj.last().unwrap()["separation"].as_f64().unwrap() >= 4.0);
    assert!(f("area_drift") < 1e-10 && f("volume_drift") < 1e-9, "rigid");
    assert!((f("z_lift_near_center") - 4.5).abs() < 1e-2);
    assert!((f("z_lift_near_wall") - 2.5).abs() < 1e-2);
    let dc = f("z_final_near_center") - f("z_lift_near_center");
    let dw = f("z_lift_near_wall") - f("z_final_near_wall");
    assert_eq!((dc, dw), (f("delta_near_center"), f("delta_near_wall")));
    assert!(f("min_gap") > 0.5 && f("min_wall_gap") > 1.5);
}

/// A platelet near the center passes a red blood cell nearer the wall, coarse (level 1, wall
/// spacing 1): as in the seed's Fig. 8, the platelet is displaced and the cell hardly (its lift
/// subtracted); the cell's area holds, the platelet is rigid.
#[test]
fn a_coarse_cell_platelet_collision_displaces_the_platelet_and_hardly_the_cell() {
    let o = run(
        "run collision --pair cp --lz 12 --ca 1 --z0 4.5 --dy 0 --dz 2.5 --dx 4 --dx-end 4 --fidelity draft --level 1 --wall-spacing 1 --json",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {}", v[k]));
    let (dc, dw) = (f("delta_near_center"), f("delta_near_wall"));
    eprintln!(
        "cp: Δ {dc:.4} (platelet) / {dw:.4} (cell), z {:.4} / {:.4} (alone {:.4} / {:.4}), {} steps, gap {:.3}, area {:.2e}",
        f("z_final_near_center"), f("z_final_near_wall"), f("z_lift_near_center"),
        f("z_lift_near_wall"), v["steps"], f("min_gap"), f("area_drift")
    );
    assert_eq!(v["simulated"], true);
    let traj = v["trajectory"].as_array().unwrap();
    assert!(traj.last().unwrap()["separation"].as_f64().unwrap() >= 4.0);
    assert!(f("area_drift") < 5e-3 && f("volume_drift") < 1e-6);
    assert!(
        (f("z_lift_near_center") - 4.5).abs() < 1e-2,
        "a lone platelet does not lift"
    );
    assert!(f("z_lift_near_wall") > 2.0, "a lone cell lifts");
    assert!(dc > 0.02 && dw.abs() < 0.2 * dc, "Δ {dc} {dw}");
}

/// A 1 µm rigid sphere near the center passes a red blood cell nearer the wall, coarse (level 1,
/// wall spacing 1): like the platelet, the sphere is displaced and the cell hardly; a lone sphere does
/// not lift.
#[test]
fn a_coarse_cell_sphere_collision_displaces_the_sphere_and_hardly_the_cell() {
    let o = run(
        "run collision --pair cs --sphere-diameter-um 1 --lz 12 --ca 1 --z0 4.5 --dy 0 --dz 2.5 --dx 4 --dx-end 4 --fidelity draft --level 1 --wall-spacing 1 --json",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {}", v[k]));
    let (dc, dw) = (f("delta_near_center"), f("delta_near_wall"));
    eprintln!(
        "cs: Δ {dc:.4} (sphere) / {dw:.4} (cell), z {:.4} / {:.4} (alone {:.4} / {:.4}), {} steps, gap {:.3}",
        f("z_final_near_center"), f("z_final_near_wall"), f("z_lift_near_center"),
        f("z_lift_near_wall"), v["steps"], f("min_gap")
    );
    assert_eq!(v["pair"], "cs");
    assert!(
        v["trajectory"].as_array().unwrap().last().unwrap()["separation"]
            .as_f64()
            .unwrap()
            >= 4.0
    );
    assert!(f("area_drift") < 5e-3);
    assert!(
        (f("z_lift_near_center") - 4.5).abs() < 1e-2,
        "a lone sphere does not lift"
    );
    assert!(dc > 0.02 && dw.abs() < 0.2 * dc, "Δ {dc} {dw}");
}

#[test]
fn run_collision_refuses_bad_input_naming_the_field_and_skips_pairs_beyond_the_cutoff() {
    let dir = std::env::temp_dir().join(format!("hemoflux-collision-bad-{}", std::process::id()));
    let base = "--lz 12 --ca 1 --fidelity draft";
    for (args, field) in [
        ("--pair xy --z0 4 --dy 0 --dz 1", "pair"),
        ("--pair cc --z0 4 --dy 0 --dz 0", "dz"),
        ("--pair cc --z0 3 --dy 0 --dz 2", "dz"),
        ("--pair cc --z0 4 --dy 5 --dz 1", "dy"),
        ("--pair cc --z0 4 --dy 0 --dz 1 --dx 2", "dx"),
        ("--pair cc --z0 7 --dy 0 --dz 1", "z0"),
        ("--pair cc --z0 4 --dy 0 --dz 1 --cutoff 0", "cutoff"),
        ("--pair pp --z0 0.5 --dy 0 --dz 0.1", "z0"),
        ("--pair pp --z0 1 --dy 0 --dz 0.5", "dz"),
        ("--pair pp --z0 6.5 --dy 0 --dz 1", "z0"),
        ("--pair cp --z0 0.5 --dy 0 --dz 0.1", "z0"),
        ("--pair cp --z0 2.5 --dy 0 --dz 1.5", "dz"),
        ("--pair pc --z0 4 --dy 0 --dz 3.5", "dz"),
        (
            "--pair cs --z0 4 --dy 0 --dz 1 --sphere-diameter-um 0.3",
            "sphere_radius",
        ),
        (
            "--pair cs --z0 4 --dy 0 --dz 1 --sphere-diameter-um 6",
            "sphere_radius",
        ),
        ("--pair sc --z0 4 --dy 0 --dz 3.8", "dz"),
        ("--pair pp --z0 4.5 --dy 0 --dz 1 --phase 64", "phase"),
        ("--pair cc --z0 4 --dy 0 --dz 1 --dx 10 --phase 3", "phase"),
        (
            "--pair pp --z0 4.5 --dy 0 --dz 1 --roughness 0",
            "roughness",
        ),
        (
            "--pair pp --z0 4.5 --dy 0 --dz 1 --roughness 0.3",
            "roughness",
        ),
        (
            "--pair cc --z0 4 --dy 0 --dz 1 --roughness 0.02",
            "roughness",
        ),
    ] {
        let o = run(&format!(
            "run collision {base} {args} --out {}",
            dir.display()
        ));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(field), "{args:?} should name {field}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(!dir.exists(), "{args:?} left output behind");
    }
    let o = run(&format!(
        "run collision {base} --pair cc --z0 5 --dy 0 --dz 3.5 --json"
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["simulated"], false);
    assert_eq!(v["delta_near_center"], 0.0);
    assert_eq!(v["steps"], 0);
}

/// `hemoflux run table` runs a small grid (two quick draft collisions sharing their lift
/// trajectories: the second computes none), writes the table in the theory's format and every run's
/// line; bad axes are refused naming them, with nothing written.
#[test]
fn run_table_builds_a_small_table_in_the_theory_format() {
    let dir = std::env::temp_dir().join(format!("hemoflux-table-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (table, runs) = (dir.join("cc.json"), dir.join("runs.csv"));
    let base = "run table --pair cc --lz 12 --ca 1 --fidelity draft --dx 4 --dx-end 4";
    let o = run(&format!(
        "{base} --z0 4 --dy 0,0.5 --dz 2.5 --out {} --runs {}",
        table.display(),
        runs.display()
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&table).unwrap()).unwrap();
    assert_eq!(t["z"], serde_json::json!([4.0]));
    assert_eq!(t["dy"], serde_json::json!([0.0, 0.5]));
    for body in ["near_center", "near_wall"] {
        let values: Vec<f64> = t[body][0]
            .as_array()
            .unwrap()
            .iter()
            .map(|row| row[0].as_f64().unwrap())
            .collect();
        assert!(
            values.iter().all(|v| v.is_finite() && *v >= 0.0),
            "{body}: {values:?}"
        );
    }
    let csv = std::fs::read_to_string(&runs).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3, "{csv}");
    let column = |name: &str| lines[0].split(',').position(|c| c == name).unwrap();
    let lift = column("lift_seconds");
    let seconds: Vec<f64> = lines[1..]
        .iter()
        .map(|l| l.split(',').nth(lift).unwrap().parse().unwrap())
        .collect();
    assert!(
        seconds[0] > 0.0 && seconds[1] == 0.0,
        "lift reused: {seconds:?}"
    );
    for (args, field) in [
        ("--z0 5,4 --dy 0 --dz 1", "z0"),
        ("--z0 4 --dy 0 --dz 1,1", "dz"),
        ("--z0 4 --dy 0 --dz 3", "dz"),
        ("--z0 4 --dy 0 --dz 1 --orientation sideways", "orientation"),
        ("--z0 4 --dy 0 --dz 1 --roughness 0.02", "roughness"),
    ] {
        let fresh = dir.join("bad.json");
        let o = run(&format!("{base} {args} --out {}", fresh.display()));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(field), "{args:?} should name {field}: {err}");
        assert!(!fresh.exists(), "{args:?} wrote a table");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
