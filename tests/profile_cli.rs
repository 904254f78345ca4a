//! `hemoflux profile` end to end: the real binary on the shipped examples, its outputs, and its refusal
//! of bad input (exit code 2, one line naming the field, nothing written).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_hemoflux")
}

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples")
        .join(name)
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("profile_cli")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .output()
        .expect("hemoflux runs")
}

#[test]
fn profile_writes_csv_and_summary_and_prints_json() {
    let dir = scratch("ok");
    let out = dir.join("result");
    let o = run(&[
        "profile",
        example("theory-poiseuille.json").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: Value = serde_json::from_slice(&o.stdout).expect("stdout is one JSON object");
    for key in [
        "cfl_thickness_a",
        "cfl_thickness_um",
        "centerline_phi",
        "newton_iterations",
        "residual",
        "seconds",
    ] {
        assert!(v[key].is_number(), "missing {key} in {v}");
    }
    let history = v["newton_history"].as_array().expect("Newton history");
    assert_eq!(
        history.len() as u64,
        v["newton_iterations"].as_u64().unwrap()
    );
    assert!(history.last().unwrap()["residual"].as_f64().unwrap() <= 1e-10);
    let l = v["cfl_thickness_a"].as_f64().unwrap();
    assert!((v["cfl_thickness_um"].as_f64().unwrap() - 2.82 * l).abs() < 1e-9);
    assert!(v["residual"].as_f64().unwrap() <= 1e-10);
    let csv = std::fs::read_to_string(out.join("profile.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("ht,z_a,z_um,phi_c"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    // Full channel, nodes of a/16: 2 · 96 + 1 rows from z = 0 to z = 12, symmetric.
    assert_eq!(rows.len(), 193);
    assert_eq!(rows[0][1], 0.0);
    assert!((rows[192][1] - 12.0).abs() < 1e-9);
    assert!((rows[10][3] - rows[182][3]).abs() < 1e-15);
    // Heights in µm beside those in a.
    assert!(rows.iter().all(|r| (r[2] - 2.82 * r[1]).abs() < 1e-5));
    // The channel mean of φ is the hematocrit. The solver holds the mean of its exponentially fitted
    // profile to Ht (docs/theory.md); the trapezoid rule over the nodes written here differs from it
    // by O(h²) where the profile bends within an element: 7e-4 relative on this input at a/16.
    let mean: f64 = rows
        .windows(2)
        .map(|w| 0.5 * (w[0][3] + w[1][3]) * (w[1][1] - w[0][1]))
        .sum::<f64>()
        / 12.0;
    assert!((mean - 0.2).abs() < 1e-3 * 0.2, "mean {mean}");
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["cfl_thickness_a"], v["cfl_thickness_a"]);
    // The curves drawn, as a study's profile.svg: one path per hematocrit, the title naming the input.
    let svg = std::fs::read_to_string(out.join("profile.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
        "{svg}"
    );
    assert!(svg.contains("theory-poiseuille.json"), "{svg}");
    assert_eq!(
        svg.matches("<polyline").count(),
        1,
        "one hematocrit, one curve"
    );
}

/// `hemoflux profile INPUT --ht 0.1,0.2,0.3 --json` into `dir`, which must succeed: its summaries.
fn scan(input: &Path, dir: &Path) -> Vec<Value> {
    let o = run(&[
        "profile",
        input.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--ht",
        "0.1,0.2,0.3",
        "--json",
    ]);
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    v.as_array().expect("a scan prints an array").clone()
}

#[test]
fn a_hematocrit_scan_gives_an_array_and_a_thinning_cell_free_layer() {
    let dir = scratch("scan");
    let summaries = scan(&example("theory-poiseuille.json"), &dir);
    let l: Vec<f64> = summaries
        .iter()
        .map(|s| s["cfl_thickness_a"].as_f64().unwrap())
        .collect();
    assert_eq!(l.len(), 3);
    assert!(l[0] > l[1] && l[1] > l[2], "cell-free layer {l:?}");
}

#[test]
fn trace_species_report_their_peak_and_wall_enrichment() {
    for name in ["theory-platelets.json", "theory-spheres.json"] {
        let dir = scratch(name);
        let o = run(&[
            "profile",
            example(name).to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--json",
        ]);
        assert!(
            o.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let v: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert!(
            v["trace_peak_z_a"].is_number() && v["trace_wall_ratio"].as_f64().unwrap() > 1.0,
            "{v}"
        );
        let header = std::fs::read_to_string(dir.join("profile.csv")).unwrap();
        assert!(header.starts_with("ht,z_a,z_um,phi_c,trace\n"));
    }
}

/// Each bad input: exit code 2, one line on stderr naming `field`, and no output directory.
fn assert_refused(name: &str, input: &Value, extra: &[&str], field: &str) {
    let dir = scratch(&format!("bad-{name}"));
    let path = dir.join("input.json");
    std::fs::write(&path, serde_json::to_string(input).unwrap()).unwrap();
    refused_file(name, &path, extra, field);
}

fn refused_file(name: &str, path: &Path, extra: &[&str], field: &str) {
    let out = path.parent().unwrap().join("out");
    let mut args = vec![
        "profile",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{name}: exit {:?}, stderr {stderr}",
        o.status.code()
    );
    assert_eq!(stderr.trim_end().lines().count(), 1, "{name}: {stderr}");
    assert!(
        stderr.contains(field),
        "{name}: '{stderr}' does not name {field}"
    );
    assert!(!out.exists(), "{name}: wrote {}", out.display());
}

#[test]
fn bad_input_is_refused_naming_the_field_and_writes_nothing() {
    let base: Value =
        serde_json::from_str(&std::fs::read_to_string(example("theory-poiseuille.json")).unwrap())
            .unwrap();
    let with = |f: &dyn Fn(&mut Value)| {
        let mut v = base.clone();
        f(&mut v);
        v
    };
    assert_refused(
        "missing",
        &with(&|v| drop(v.as_object_mut().unwrap().remove("lz"))),
        &[],
        "lz",
    );
    assert_refused("ht-zero", &with(&|v| v["ht"] = 0.0.into()), &[], "ht");
    assert_refused("ht-one", &with(&|v| v["ht"] = 1.0.into()), &[], "ht");
    assert_refused("ht-flag", &base, &["--ht", "0.2,-0.1"], "ht");
    assert_refused(
        "empty-axis",
        &with(&|v| v["tables"]["cc"]["dy"] = Value::Array(vec![])),
        &[],
        "tables.cc.dy",
    );
    assert_refused(
        "non-increasing",
        &with(&|v| v["tables"]["cc"]["dz"][3] = 0.1.into()),
        &[],
        "tables.cc.dz[3]",
    );
    assert_refused(
        "kappa",
        &with(&|v| v["kappa"] = (-0.5).into()),
        &[],
        "kappa",
    );
    assert_refused(
        "unknown",
        &with(&|v| v["tables"]["cc"]["colour"] = "red".into()),
        &[],
        "colour",
    );
    assert_refused(
        "cp-missing",
        &with(&|v| v["trace"] = serde_json::json!({"species": "sphere", "diameter_um": 1.0})),
        &[],
        "tables.cp",
    );
    // A NaN as Python's json module writes it.
    let dir = scratch("bad-nan");
    let path = dir.join("input.json");
    let text = serde_json::to_string(&with(&|v| {
        v["tables"]["cc"]["near_wall"][2][1][4] = 12345.5.into()
    }))
    .unwrap();
    std::fs::write(&path, text.replace("12345.5", "NaN")).unwrap();
    refused_file("nan", &path, &[], "tables.cc.near_wall[2][1][4]");
}

/// `--ht 0.05,…,0.5` on the synthetic input: the hematocrits that solve are written (profile.csv
/// and one summary each), the ones beyond packing are named on stderr and in summary.json, and the
/// exit code is 3 (some solved, some did not).
#[test]
fn a_hematocrit_scan_writes_what_solves_and_names_what_does_not() {
    let dir = scratch("partial");
    let hts = "0.05,0.1,0.15,0.2,0.25,0.3,0.35,0.4,0.45,0.5";
    let o = run(&[
        "profile",
        example("theory-poiseuille.json").to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--ht",
        hts,
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "stderr: {stderr}");
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let entries = v.as_array().unwrap();
    assert_eq!(entries.len(), 10);
    let failed: Vec<f64> = entries
        .iter()
        .filter(|e| e.get("error").is_some())
        .map(|e| e["ht"].as_f64().unwrap())
        .collect();
    assert!(!failed.is_empty() && failed.len() < 10, "{v}");
    for h in &failed {
        assert!(stderr.contains(&format!("error: Ht {h}: ")), "{stderr}");
        assert!(stderr.contains("exceeds the maximum packing"), "{stderr}");
    }
    let solved: Vec<f64> = entries
        .iter()
        .filter(|e| e.get("cfl_thickness_a").is_some())
        .map(|e| e["ht"].as_f64().unwrap())
        .collect();
    assert_eq!(solved.len() + failed.len(), 10);
    let csv = std::fs::read_to_string(dir.join("profile.csv")).unwrap();
    for h in &solved {
        assert!(
            csv.lines().any(|l| l.starts_with(&format!("{h},"))),
            "Ht {h} missing"
        );
    }
    for h in &failed {
        assert!(
            !csv.lines().any(|l| l.starts_with(&format!("{h},"))),
            "Ht {h} written"
        );
    }
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary, v);
}

/// `--fit-d-bar` on the synthetic Poiseuille input for targets 0.1, 0.5, 0.8 and 1.2 a: a fitted
/// layer is its target within 0.1 %, and a target no D̄ in [0, 1] gives exits 2 naming why, with
/// nothing written.
#[test]
fn the_d_bar_fit_hits_its_target_or_says_why_not() {
    for target in [0.1, 0.5, 0.8, 1.2] {
        let dir = scratch(&format!("fit-{target}"));
        let out = dir.join("result");
        let o = run(&[
            "profile",
            example("theory-poiseuille.json").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--fit-d-bar",
            &target.to_string(),
            "--json",
        ]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        match o.status.code() {
            Some(0) => {
                let v: Value = serde_json::from_slice(&o.stdout).unwrap();
                let l = v["cfl_thickness_a"].as_f64().unwrap();
                eprintln!("target {target} a: D̄ = {}, l = {l}", v["d_bar"]);
                assert!(
                    (l - target).abs() <= 1e-3 * target,
                    "target {target}: l = {l}"
                );
            }
            Some(2) => {
                eprintln!("target {target} a: {stderr}");
                assert!(
                    stderr
                        .starts_with("error: fit_d_bar: no D̄ in [0, 1] gives a cell-free layer of"),
                    "{stderr}"
                );
                assert!(stderr.contains("the layers found lie between"), "{stderr}");
                assert!(!out.exists(), "target {target}: wrote {}", out.display());
            }
            code => panic!("target {target}: exit {code:?}: {stderr}"),
        }
    }
}

/// A link planted in the output directory where a temporary file would go (`.profile.csv.tmp`, the
/// name the earlier writer used) is not followed: the file it points to is left as it was.
#[cfg(unix)]
#[test]
fn a_planted_link_in_the_output_directory_is_not_followed() {
    let dir = scratch("symlink");
    let out = dir.join("result");
    std::fs::create_dir_all(&out).unwrap();
    let victim = dir.join("victim.txt");
    std::fs::write(&victim, "precious").unwrap();
    for name in [".profile.csv.tmp", ".summary.json.tmp"] {
        std::os::unix::fs::symlink(&victim, out.join(name)).unwrap();
    }
    let o = run(&[
        "profile",
        example("theory-poiseuille.json").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
    assert!(std::fs::read_to_string(out.join("profile.csv"))
        .unwrap()
        .starts_with("ht,z_a,z_um,phi_c\n"));
}

/// The demo's own tables (data/demo): at the study's element size the profiles carry no grid-scale
/// structure (largest |φ_i − (φ_{i−1} + φ_{i+1})/2| below 0.5 % of max φ, the summary's
/// `grid_oscillation`, also checked here on the written curve over the whole channel), and the
/// cell-free layer thins as Ht grows.
#[test]
fn the_demo_tables_give_profiles_without_grid_scale_structure() {
    let dir = scratch("demo-tables");
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/demo/theory-input.json");
    let summaries = scan(&input, &dir);
    assert_eq!(summaries.len(), 3);
    let mut layers = Vec::new();
    for s in &summaries {
        let oscillation = s["grid_oscillation"].as_f64().unwrap();
        assert!(
            oscillation < 5e-3,
            "Ht {}: grid_oscillation {oscillation}",
            s["ht"]
        );
        layers.push(s["cfl_thickness_a"].as_f64().unwrap());
    }
    assert!(
        layers[0] > layers[1] && layers[1] > layers[2],
        "cell-free layer {layers:?}"
    );
    // The written curve, mirrored about the centerline: the same bound across it.
    let csv = std::fs::read_to_string(dir.join("profile.csv")).unwrap();
    for ht in ["0.1", "0.2", "0.3"] {
        let phi: Vec<f64> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').collect::<Vec<_>>())
            .filter(|c| c[0] == ht)
            .map(|c| c[3].parse().unwrap())
            .collect();
        let max = phi.iter().copied().fold(0.0, f64::max);
        let worst = phi
            .windows(3)
            .map(|w| (w[1] - 0.5 * (w[0] + w[2])).abs() / max)
            .fold(0.0, f64::max);
        assert!(
            phi.len() > 500 && worst < 5e-3,
            "Ht {ht}: {worst} over {} nodes",
            phi.len()
        );
    }
}

/// The poiseuille example with an `uncertainty` section: the lift's (ln ξ, α) along a ridge and
/// every cc entry uncertain by 10 % of itself (at least 0.002 a).
fn uncertain_example() -> Value {
    let mut v: Value =
        serde_json::from_str(&std::fs::read_to_string(example("theory-poiseuille.json")).unwrap())
            .unwrap();
    v["element_size"] = 0.125.into();
    v["integration_step"] = 0.1.into();
    let sigma = |t: &Value| -> Value {
        let planes: Vec<Value> = t
            .as_array()
            .unwrap()
            .iter()
            .map(|p| {
                p.as_array()
                    .unwrap()
                    .iter()
                    .map(|r| {
                        r.as_array()
                            .unwrap()
                            .iter()
                            .map(|x| Value::from((0.1 * x.as_f64().unwrap()).max(0.002)))
                            .collect::<Vec<_>>()
                            .into()
                    })
                    .collect::<Vec<Value>>()
                    .into()
            })
            .collect();
        planes.into()
    };
    let cc = v["tables"]["cc"].clone();
    v["uncertainty"] = serde_json::json!({
        "lift_covariance": [[0.01, 0.0099], [0.0099, 0.01]],
        "tables": { "cc": {
            "near_center": sigma(&cc["near_center"]),
            "near_wall": sigma(&cc["near_wall"]),
        }},
    });
    v
}

/// `--uncertainty N`: the summary carries each quantity's median and 90 % interval around the
/// plain solve's number, the draws' count and the seed; the CSV the band's columns, ordered
/// low ≤ median ≤ high; the SVG the band; and the same seed gives the same numbers.
#[test]
fn uncertainty_gives_intervals_and_a_band_deterministically() {
    let dir = scratch("uncertainty");
    let path = dir.join("input.json");
    std::fs::write(&path, uncertain_example().to_string()).unwrap();
    let solve = |name: &str| {
        let out = dir.join(name);
        let o = run(&[
            "profile",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--uncertainty",
            "16",
            "--seed",
            "4",
            "--json",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (serde_json::from_slice::<Value>(&o.stdout).unwrap(), out)
    };
    let (v, out) = solve("first");
    let u = &v["uncertainty"];
    assert_eq!(
        (u["draws"].as_u64(), u["seed"].as_u64()),
        (Some(16), Some(4))
    );
    let failed: u64 = u["failed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["count"].as_u64().unwrap())
        .sum();
    assert_eq!(u["solved"].as_u64().unwrap() + failed, 16);
    let l = &u["quantities"]["cfl_thickness_a"];
    let (lo, hi) = (l["low"].as_f64().unwrap(), l["high"].as_f64().unwrap());
    assert!(lo < hi, "{l}");
    assert!(
        lo - 0.5 < v["cfl_thickness_a"].as_f64().unwrap()
            && v["cfl_thickness_a"].as_f64().unwrap() < hi + 0.5
    );
    let um = &u["quantities"]["cfl_thickness_um"];
    assert!((um["median"].as_f64().unwrap() / l["median"].as_f64().unwrap() - 2.82).abs() < 1e-9);
    let csv = std::fs::read_to_string(out.join("profile.csv")).unwrap();
    assert!(csv.starts_with("ht,z_a,z_um,phi_c,phi_c_low,phi_c_median,phi_c_high\n"));
    for row in csv.lines().skip(1) {
        let c: Vec<f64> = row.split(',').map(|x| x.parse().unwrap()).collect();
        assert!(c[4] <= c[5] && c[5] <= c[6], "{row}");
        assert!((c[2] - 2.82 * c[1]).abs() < 1e-5, "{row}");
    }
    let svg = std::fs::read_to_string(out.join("profile.svg")).unwrap();
    assert!(svg.contains("<polygon") && svg.contains("90 % of draws"));
    let (again, _) = solve("second");
    assert_eq!(again["uncertainty"]["quantities"], u["quantities"]);
}

/// Bad requests for draws are refused naming the field, before anything is written.
#[test]
fn bad_uncertainty_requests_are_refused_naming_the_field() {
    let good = uncertain_example();
    assert_refused(
        "draws-zero",
        &good,
        &["--uncertainty", "0"],
        "--uncertainty",
    );
    assert_refused(
        "draws-huge",
        &good,
        &["--uncertainty", "10001"],
        "--uncertainty",
    );
    assert_refused(
        "draws-with-fit",
        &good,
        &["--uncertainty", "4", "--fit-d-bar", "2"],
        "--uncertainty",
    );
    let mut plain = good.clone();
    plain.as_object_mut().unwrap().remove("uncertainty");
    assert_refused("no-section", &plain, &["--uncertainty", "4"], "uncertainty");
    let mut negative = good.clone();
    negative["uncertainty"]["tables"]["cc"]["near_wall"][0][0][0] = (-0.1).into();
    assert_refused(
        "negative-sigma",
        &negative,
        &["--uncertainty", "4"],
        "uncertainty.tables.cc.near_wall[0][0][0]",
    );
    let mut indefinite = good;
    indefinite["uncertainty"]["lift_covariance"] = serde_json::json!([[0.01, 0.02], [0.02, 0.01]]);
    assert_refused(
        "indefinite",
        &indefinite,
        &["--uncertainty", "4"],
        "uncertainty.lift_covariance",
    );
}

/// `--sensitivity`: sensitivity.json beside the profile, ξ and α first and then every cc entry,
/// each with its share of l's variance under the stated uncertainties; not with `--fit-d-bar`.
#[test]
fn sensitivity_writes_the_derivatives_and_their_shares() {
    let dir = scratch("sensitivity");
    let path = dir.join("input.json");
    let input = uncertain_example();
    std::fs::write(&path, input.to_string()).unwrap();
    let out = dir.join("out");
    let o = run(&[
        "profile",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--sensitivity",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("linearized σ_l"));
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sensitivity.json")).unwrap())
            .unwrap();
    let s = &v[0];
    let cc = &input["tables"]["cc"];
    let size = |t: &Value| {
        let t = t.as_array().unwrap();
        t.len() * t[0].as_array().unwrap().len() * t[0][0].as_array().unwrap().len()
    };
    let params = s["parameters"].as_array().unwrap();
    assert_eq!(params.len(), 2 + 2 * size(&cc["near_center"]));
    assert_eq!(
        (
            params[0]["parameter"].as_str(),
            params[1]["parameter"].as_str()
        ),
        (Some("lift.xi"), Some("lift.alpha"))
    );
    assert_eq!(params[2]["parameter"], "tables.cc.near_center[0][0][0]");
    let shares: f64 = params[2..]
        .iter()
        .map(|p| p["share"][0].as_f64().unwrap())
        .sum::<f64>()
        + s["lift_share"][0].as_f64().unwrap();
    assert!((shares - 1.0).abs() < 1e-9, "{shares}");
    assert_refused(
        "sensitivity-with-fit",
        &input,
        &["--sensitivity", "--fit-d-bar", "2"],
        "--sensitivity",
    );
}

fn settled_input() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../data/studies/lz12-ca1-draft-settled/uncertainty/input-dbar0.014.json")
}

/// `hemoflux design` on the settled default grid's input at D̄ = 0.014: the Ht it names gives the
/// target when solved; a target beyond the range's reach is refused naming `target` and the range,
/// and the cell-free layer's jump at low Ht (the first peak moving to the centerline) is named as a
/// jump, not taken for a root.
#[test]
fn design_finds_the_hematocrit_of_a_target_layer_or_says_what_is_reachable() {
    let o = run(&[
        "design",
        settled_input().to_str().unwrap(),
        "--quantity",
        "cfl_thickness_um",
        "--target",
        "8.3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a: Value = serde_json::from_slice(&o.stdout).unwrap();
    let ht = a["root"]["ht"].as_f64().unwrap();
    assert!(0.05 < ht && ht < 0.45, "{a}");
    let dir = scratch("design");
    let s = run(&[
        "profile",
        settled_input().to_str().unwrap(),
        "--ht",
        &ht.to_string(),
        "--out",
        dir.join("at-root").to_str().unwrap(),
        "--json",
    ]);
    let v: Value = serde_json::from_slice(&s.stdout).unwrap();
    assert!(
        (v["cfl_thickness_um"].as_f64().unwrap() - 8.3).abs() < 8.3e-3,
        "{v}"
    );
    for (target, words) in [("12", "jumps"), ("3", "reaches")] {
        let o = run(&[
            "design",
            settled_input().to_str().unwrap(),
            "--quantity",
            "cfl_thickness_um",
            "--target",
            target,
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("target") && err.contains(words), "{err}");
    }
    let o = run(&[
        "design",
        settled_input().to_str().unwrap(),
        "--quantity",
        "thickness",
        "--target",
        "8",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("quantity"));
}

/// `hemoflux plot table`: one SVG per table of a theory input, a cell per entry with its value in
/// its tooltip; a table the theory would refuse is refused naming the field, nothing written.
#[test]
fn plot_table_draws_each_table_and_refuses_a_bad_one() {
    let dir = scratch("plot-table");
    let out = dir.join("out");
    let o = run(&[
        "plot",
        "table",
        example("theory-platelets.json").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let input: Value =
        serde_json::from_str(&std::fs::read_to_string(example("theory-platelets.json")).unwrap())
            .unwrap();
    for name in ["cc", "cp", "pp"] {
        let svg = std::fs::read_to_string(out.join(format!("table-{name}.svg"))).unwrap();
        let t = &input["tables"][name];
        let n = |k: &str| t[k].as_array().unwrap().len();
        // One tooltip per entry of each body.
        assert_eq!(
            svg.matches("<title>").count(),
            2 * n("z") * n("dy") * n("dz"),
            "{name}"
        );
    }
    let mut bad = input.clone();
    bad["tables"]["pp"]["near_wall"][0][0][0] = (-1.0).into();
    let path = dir.join("bad.json");
    std::fs::write(&path, bad.to_string()).unwrap();
    let out = dir.join("bad-out");
    let o = run(&[
        "plot",
        "table",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("tables.pp.near_wall[0][0][0]"));
    assert!(!out.exists());
}
