//! `hemoflux bim solve` end to end: the real binary on shipped specs, its JSON report checked against
//! closed forms, and its refusal of bad input (exit code 2, one line naming the field).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hemoflux"))
        .args(args)
        .output()
        .expect("hemoflux runs")
}

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples")
        .join(name)
}

fn write_spec(name: &str, text: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bim_cli");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A sphere translating at U = e_x in free space: the force is 6π within the level-3 mesh's 0.3 %,
/// and the report carries the prescribed motion back.
#[test]
fn bim_solve_reports_the_drag_of_a_translating_sphere() {
    let o = run(&[
        "bim",
        "solve",
        example("bim-sphere-free.json").to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let f = v["bodies"][0]["force"][0].as_f64().unwrap();
    let want = 6.0 * std::f64::consts::PI;
    assert!((f / want - 1.0).abs() < 3e-3, "force {f}");
    assert_eq!(v["bodies"][0]["velocity"][0].as_f64(), Some(1.0));
    assert_eq!(v["unknowns"].as_u64(), Some(1926));
}

/// The cubic-array example: F = 1 gives U_s = 1/(6π K) with K(0.125) = 4.292 within 1 %.
#[test]
fn bim_solve_in_a_periodic_box_gives_the_cubic_array_mobility() {
    let o = run(&[
        "bim",
        "solve",
        example("bim-cubic-array.json").to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let u = v["bodies"][0]["velocity"][0].as_f64().unwrap();
    let k = 1.0 / (6.0 * std::f64::consts::PI * u);
    assert!((k / 4.292 - 1.0).abs() < 0.01, "K = {k}");
}

#[test]
fn bim_solve_rejects_bad_input_naming_the_field() {
    let sphere = r#"{ "shape": { "kind": "sphere", "radius": 1.0 }, "center": [0, 0, 0] }"#;
    let cases: Vec<(&str, String)> = vec![
        ("bodies", r#"{ "bodies": [] }"#.to_string()),
        ("bodies[0].level", format!(r#"{{ "bodies": [{}] }}"#, sphere.replace("}, \"center\"", "}, \"level\": 9, \"center\""))),
        ("bodies[0].shape.radius", r#"{ "bodies": [{ "shape": { "kind": "sphere", "radius": -1 }, "center": [0, 0, 0] }] }"#.to_string()),
        ("bodies[0].colour", format!(r#"{{ "bodies": [{}] }}"#, sphere.replace("\"center\"", "\"colour\": 1, \"center\""))),
        ("box[2]", format!(r#"{{ "box": [4, 4, 0], "bodies": [{}] }}"#, sphere)),
        ("bodies[0].center[0]", format!(r#"{{ "box": [4, 4, 4], "bodies": [{}] }}"#, sphere.replace("[0, 0, 0]", "[-1, 2, 2]"))),
        ("wall_spacing", format!(r#"{{ "box": [8, 8, 8], "wall": true, "bodies": [{}] }}"#, sphere.replace("[0, 0, 0]", "[4, 4, 4]"))),
        ("wall_spacing", format!(r#"{{ "box": [8, 8, 8], "wall": true, "wall_spacing": 0.3, "bodies": [{}] }}"#, sphere.replace("[0, 0, 0]", "[4, 4, 4]"))),
        ("wall", format!(r#"{{ "wall": true, "wall_spacing": 0.5, "bodies": [{}] }}"#, sphere)),
        ("bodies[0].center", format!(r#"{{ "box": [8, 8, 8], "wall": true, "wall_spacing": 0.5, "bodies": [{}] }}"#, sphere.replace("[0, 0, 0]", "[4, 4, 0.5]"))),
        ("background.kind", format!(r#"{{ "box": [8, 8, 8], "background": {{ "kind": "shear" }}, "bodies": [{}] }}"#, sphere.replace("[0, 0, 0]", "[4, 4, 4]"))),
        ("bodies[0].angular_velocity", format!(r#"{{ "bodies": [{}] }}"#, sphere.replace("\"center\"", "\"velocity\": [1, 0, 0], \"center\""))),
        ("bodies[0].velocity", format!(r#"{{ "bodies": [{}] }}"#, sphere.replace("\"center\"", "\"force\": [1, 0, 0], \"velocity\": [1, 0, 0], \"angular_velocity\": [0, 0, 0], \"center\""))),
        ("bodies[1].center", format!(r#"{{ "bodies": [{}, {}] }}"#, sphere, sphere.replace("[0, 0, 0]", "[1.5, 0, 0]"))),
        ("bodies[0].axis", format!(r#"{{ "bodies": [{}] }}"#, sphere.replace("\"center\"", "\"axis\": [0, 0, 0], \"center\""))),
        // A sphere of diameter 2 in a box 1.8 wide overlaps its own image.
        ("bodies[0].center", format!(r#"{{ "box": [1.8, 4, 4], "bodies": [{}] }}"#, sphere.replace("[0, 0, 0]", "[0.9, 2, 2]"))),
    ];
    for (i, (field, text)) in cases.iter().enumerate() {
        let p = write_spec(&format!("bad{i}.json"), text);
        let o = run(&["bim", "solve", p.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{field}: {err}");
        assert!(
            o.stdout.is_empty(),
            "{field}: printed {:?}",
            String::from_utf8_lossy(&o.stdout)
        );
        assert!(err.contains(field), "expected {field} in: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{field}: {err}");
        if i + 1 == cases.len() {
            assert!(err.contains("its own periodic image"), "{err}");
        }
    }
}

/// A sphere pushed toward the wall at h/a = 2 in the 16³ box: λ⊥ = F/(6πU) within 2 % of Brenner's
/// 2.1255.
#[test]
fn bim_solve_with_the_wall_gives_brenner_drag() {
    let o = run(&[
        "bim",
        "solve",
        example("bim-sphere-wall.json").to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let u = v["bodies"][0]["velocity"][2].as_f64().unwrap();
    let lambda = 1.0 / (6.0 * std::f64::consts::PI * -u);
    assert!((lambda / 2.1255 - 1.0).abs() < 0.02, "λ = {lambda}");
}
