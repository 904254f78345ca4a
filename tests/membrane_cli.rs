//! `hemoflux bim capsule-shear`, `rbc-shear` and `stretch` end to end: the real binary, its JSON
//! report against small-deformation theory and the stretching trend, and its refusal of bad input
//! (exit code 2, one line naming the field).

use std::process::{Command, Output};

use serde_json::Value;

/// Runs the binary on a command line (arguments split at whitespace).
fn run(line: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hemoflux"))
        .args(line.split_whitespace())
        .output()
        .expect("hemoflux runs")
}

fn json(o: &Output) -> Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("a JSON report")
}

/// A neo-Hookean capsule at Ca = 0.01 on the level-2 mesh: D within 3 % of (25/12) Ca, the history
/// sampled, volume kept.
#[test]
fn capsule_shear_reports_the_small_deformation_of_a_capsule() {
    let v = json(&run(
        "bim capsule-shear --law neo-hookean --ca 0.01 --level 2 --strain 0.5 --json",
    ));
    let d = v["last"]["taylor_d"].as_f64().unwrap();
    assert!((d / (25.0 / 12.0 * 0.01) - 1.0).abs() < 0.03, "D {d}");
    assert!(v["history"].as_array().unwrap().len() >= 5);
    assert!(v["last"]["volume_change"].as_f64().unwrap().abs() < 1e-6);
}

#[test]
fn membrane_commands_refuse_bad_input_naming_the_field() {
    for (args, field) in [
        ("bim capsule-shear --law skalak --ca=-1 --strain 1", "ca"),
        (
            "bim capsule-shear --law skalak --c=-3 --ca 0.1 --strain 1",
            "c",
        ),
        (
            "bim capsule-shear --law neo-hookean --c 1 --ca 0.1 --strain 1",
            "c",
        ),
        (
            "bim capsule-shear --law skalak --ca 0.1 --strain 1 --level 9",
            "level",
        ),
        ("bim rbc-shear --ca 0 --strain 1", "ca"),
        ("bim rbc-shear --ca 1 --strain NaN", "strain"),
        ("bim stretch --force-pn=-5", "force_pn"),
    ] {
        let o = run(args);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(field), "{args:?}: {err}");
        assert!(o.stdout.is_empty());
    }
}

/// Stretching at 16 and 88 pN on the level-2 cell: longer along, narrower across, in µm.
#[test]
fn stretch_lengthens_the_cell_with_the_force() {
    let at = |f: &str| {
        json(&run(&format!(
            "bim stretch --force-pn {f} --level 2 --json"
        )))
    };
    let (a, b) = (at("16"), at("88"));
    let ax = |v: &Value| v["axial_um"].as_f64().unwrap();
    let tr = |v: &Value| v["transverse_um"].as_f64().unwrap();
    assert!(ax(&b) > ax(&a) && ax(&a) > 7.9, "{} {}", ax(&a), ax(&b));
    assert!(tr(&b) < tr(&a) && tr(&a) < 7.9, "{} {}", tr(&a), tr(&b));
}
