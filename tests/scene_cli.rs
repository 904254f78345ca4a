//! `hemoflux run lift` end to end: the real binary runs a short draft lift in the walled channel and
//! writes its trajectory and summary together; bad input is refused with exit code 2 and one line
//! naming the field, and leaves no output directory behind.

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
    assert!(csv.starts_with("t,t_star,z,gap,area_change,volume_change\n"));
    assert!(csv.lines().count() > 10);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], v["steps"]);
    assert!(summary.get("trajectory").is_none());
    std::fs::remove_dir_all(&dir).unwrap();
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
