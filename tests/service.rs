//! The sweep service end to end with real processes on loopback: a `hemoflux serve` coordinator on a
//! SQLite file, `hemoflux-worker` processes, and HTTP from the test.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

mod common;
use common::*;

fn run_locally(work: f64, seed: f64) -> Value {
    let out = Command::new(hemoflux_bin())
        .args([
            "run",
            "probe",
            "--work",
            &work.to_string(),
            "--seed",
            &seed.to_string(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn the_demo_without_its_worker_beside_it_is_refused_and_writes_nothing() {
    let dir = scratch("demo-without-worker");
    let alone = dir.join("hemoflux");
    std::fs::copy(hemoflux_bin(), &alone).unwrap();
    let out = dir.join("demo");
    let run = Command::new(&alone)
        .arg("demo")
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("hemoflux-worker not found") && stderr.contains("cargo build --release"),
        "{stderr}"
    );
    assert!(!out.exists(), "the demo created {}", out.display());
}

/// The README's main command end to end: the demo loads the shipped results and answers the
/// shipped study from them (with its error bars) beside the live study its workers compute; run
/// again on the same directory it stores nothing, starts no worker and answers both as before.
#[test]
fn the_demo_answers_from_the_shipped_results_beside_its_live_study_and_reuses_both() {
    let dir = scratch("demo");
    let out = dir.join("demo");
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/results");
    let demo = || {
        let run = Command::new(hemoflux_bin())
            .arg("demo")
            .arg("--out")
            .arg(&out)
            .arg("--shipped")
            .arg(&shipped)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
        assert!(
            run.status.success(),
            "{stdout}{}",
            String::from_utf8_lossy(&run.stderr)
        );
        stdout
    };
    // Every result line under data/results, read; stored the first time (a result shipped in two
    // files is stored once) and found already there the second.
    let lines: usize = std::fs::read_dir(&shipped)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
        .map(|p| std::fs::read_to_string(p).unwrap().lines().count())
        .sum();
    let loaded = |said: &str| -> (usize, usize) {
        let line = said
            .lines()
            .find(|l| l.starts_with(&format!("shipped results: {lines} read from")))
            .unwrap_or_else(|| panic!("{lines} shipped results read: {said}"));
        let (_, counts) = line.split_once(", ").unwrap();
        let n: Vec<usize> = counts
            .split(|c: char| !c.is_ascii_digit())
            .filter_map(|w| w.parse().ok())
            .collect();
        (n[0], n[1])
    };
    let first = demo();
    let (stored, present) = loaded(&first);
    assert!(stored >= 64 && stored + present == lines, "{first}");
    let shipped_part = first
        .split("the shipped results (")
        .nth(1)
        .unwrap_or_else(|| panic!("the shipped study's answer: {first}"));
    for ht in ["0.100", "0.200", "0.300"] {
        assert!(
            shipped_part.contains(&format!("Ht {ht}: cell-free layer")),
            "{first}"
        );
    }
    assert_eq!(
        shipped_part.matches("90 % interval over").count(),
        3,
        "{first}"
    );
    let files = |d: &Path| {
        ["profile.csv", "summary.json", "lift.svg"]
            .map(|f| std::fs::read(d.join(f)).unwrap_or_else(|e| panic!("{}: {e}", d.display())))
    };
    let (live, answered) = (files(&out), files(&out.join("shipped")));
    let summary: Value = serde_json::from_slice(&answered[1]).unwrap();
    assert_eq!(
        summary["summaries"].as_array().unwrap().len(),
        3,
        "{summary}"
    );
    for s in summary["summaries"].as_array().unwrap() {
        let band = &s["uncertainty"]["quantities"]["cfl_thickness_um"];
        let [low, median, high] = ["low", "median", "high"].map(|k| band[k].as_f64().unwrap());
        assert!(
            // l is the first peak less the cell's half extent: a draw whose first peak lies
            // at the wall has l ≤ 0 (docs/theory.md "Error bars": at Ht 30 % many do).
            low.is_finite() && low < median && median < high && s["uncertainty"]["draws"] == 200,
            "an interval of l from the 200 draws: {s}"
        );
    }

    let again = demo();
    assert_eq!(loaded(&again), (0, lines), "{again}");
    assert!(again.contains("answered as it was"), "{again}");
    assert!(
        !again.contains("jobs, "),
        "no study submitted again: {again}"
    );
    assert_eq!(files(&out), live, "the live study's files as before");
    assert_eq!(
        files(&out.join("shipped")),
        answered,
        "the shipped study's files as before"
    );
}

#[test]
fn two_workers_complete_a_sweep_with_the_results_of_local_runs() {
    let dir = scratch("two-workers");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let (status, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [3, 6], "seed": {"from": 1, "to": 4, "step": 1}}),
        )
        .await;
        assert_eq!(status, 201, "{created}");
        assert_eq!(created["new_jobs"], 8);
        let id = created["id"].as_i64().unwrap();
        let _w1 = worker(&url, "w1", &["--max-idle", "5"]);
        let _w2 = worker(&url, "w2", &["--max-idle", "5"]);
        let status = wait_for(&url, id, 60.0, |v| v["complete"] == true).await;
        assert_eq!(status["counts"]["done"], 8, "{status}");
        let results = get(&url, &format!("/v1/sweeps/{id}/results")).await;
        for r in results["results"].as_array().unwrap() {
            let (work, seed) = (
                r["spec"]["work"].as_f64().unwrap(),
                r["spec"]["seed"].as_f64().unwrap(),
            );
            assert_eq!(r["output"], run_locally(work, seed), "job {work}, {seed}");
        }
    });
}

/// Lift jobs run the real boundary-integral scene in the workers: three short draft lifts (t* ≤ 1),
/// one of them released lying flat, by two single-threaded worker processes give bitwise the
/// heights, t*, step counts and drifts of `hemoflux run lift` on every core.
#[test]
fn two_workers_run_real_lift_jobs_with_the_results_of_hemoflux_run_lift() {
    let dir = scratch("lift-jobs");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let (status, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "lift", "lz": 12, "ca": [1], "z0": [2, 2.5], "fidelity": "draft", "t_star_max": 1}),
        )
        .await;
        assert_eq!(status, 201, "{created}");
        assert_eq!(created["new_jobs"], 2);
        let id = created["id"].as_i64().unwrap();
        // The same start released lying flat is another job.
        let (status, flat) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "lift", "lz": 12, "ca": [1], "z0": [2], "fidelity": "draft", "t_star_max": 1, "orientation": "wall-normal"}),
        )
        .await;
        assert_eq!(status, 201, "{flat}");
        assert_eq!(flat["new_jobs"], 1, "{flat}");
        let flat = flat["id"].as_i64().unwrap();
        let _w1 = worker(&url, "w1", &["--max-idle", "5"]);
        let _w2 = worker(&url, "w2", &["--max-idle", "5"]);
        for (sweep, jobs) in [(id, 2), (flat, 1)] {
            let status = wait_for(&url, sweep, 300.0, |v| v["complete"] == true).await;
            assert_eq!(status["counts"]["done"], jobs, "{status}");
        }
        let mut finals = Vec::new();
        for sweep in [id, flat] {
            let results = get(&url, &format!("/v1/sweeps/{sweep}/results")).await;
            for r in results["results"].as_array().unwrap() {
                let z0 = r["spec"]["z0"].as_f64().unwrap();
                let orientation = r["spec"]["orientation"].as_str().unwrap_or("vorticity");
                let out = Command::new(hemoflux_bin())
                    .args(["run", "lift", "--lz", "12", "--ca", "1", "--z0", &z0.to_string()])
                    .args(["--fidelity", "draft", "--t-star-max", "1", "--json"])
                    .args(["--orientation", orientation])
                    .output()
                    .unwrap();
                assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
                let local: Value = serde_json::from_slice(&out.stdout).unwrap();
                for key in ["z_final", "t_star_final", "steps", "area_drift", "volume_drift"] {
                    assert_eq!(r["output"][key], local[key], "z0 = {z0}, {orientation}: {key}");
                }
                let z = r["output"]["z_final"].as_f64().unwrap();
                assert!(z > z0, "z0 = {z0}, {orientation}: the cell rises");
                if z0 == 2.0 {
                    finals.push(z);
                }
            }
        }
        assert_eq!(finals.len(), 2);
        assert_ne!(finals[0], finals[1], "the flat cell follows its own trajectory");
    });
}

/// Collision jobs run the real cell–cell scene in a worker: a quick draft pair (δz = 2.5, δx = 4) by
/// a single-threaded worker gives bitwise the displacements, heights and step count of
/// `hemoflux run collision` on every core and keeps the two lone lifts in its cache directory; a pp
/// sweep is checked by the platelet's rules, a cs sweep by the sphere's size.
#[test]
fn a_worker_runs_a_real_collision_job_with_the_result_of_hemoflux_run_collision() {
    let dir = scratch("collision-jobs");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let (status, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "collision", "pair": "cc", "lz": 12, "ca": [1], "z0": [4], "dy": [0], "dz": [2.5], "dx": 4, "dx_end": 4, "fidelity": "draft"}),
        )
        .await;
        assert_eq!(status, 201, "{created}");
        let id = created["id"].as_i64().unwrap();
        let (status, refused) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "collision", "pair": "cc", "lz": 12, "ca": [1], "z0": [4], "dy": [0], "dz": [3], "dx": 4, "fidelity": "draft"}),
        )
        .await;
        assert_eq!(status, 422, "{refused}");
        assert_eq!(refused["field"], "dz[0]", "{refused}");
        // The platelet pair has its own rules: a centroid below 0.6 a is refused.
        let (status, refused) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "collision", "pair": "pp", "lz": 12, "ca": [1], "z0": [3, 0.5], "dy": [0], "dz": [0.1], "dx": 4, "fidelity": "draft"}),
        )
        .await;
        assert_eq!(status, 422, "{refused}");
        assert_eq!(refused["field"], "z0[1]", "{refused}");
        let (status, refused) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "collision", "pair": "cs", "sphere_diameter_um": 0.1, "lz": 12, "ca": [1], "z0": [4], "dy": [0], "dz": [2.5], "dx": 4, "dx_end": 4, "fidelity": "draft"}),
        )
        .await;
        assert_eq!(status, 422, "{refused}");
        assert_eq!(refused["field"], "sphere_diameter_um", "{refused}");
        let cache = dir.join("lifts");
        let cache_arg = cache.display().to_string();
        let _w = worker(&url, "w1", &["--max-idle", "5", "--cache-dir", &cache_arg]);
        let status = wait_for(&url, id, 600.0, |v| v["complete"] == true).await;
        assert_eq!(status["counts"]["done"], 1, "{status}");
        let stored = std::fs::read_dir(&cache).unwrap().count();
        assert_eq!(stored, 2, "the worker kept both lone lifts on disk");
        let results = get(&url, &format!("/v1/sweeps/{id}/results")).await;
        let r = &results["results"][0];
        // The local run reads the worker's lone lifts from the shared cache (read-back is bitwise,
        // tested in the core crate) and computes the pair itself.
        let out = Command::new(hemoflux_bin())
            .args(["run", "collision", "--pair", "cc", "--lz", "12", "--ca", "1", "--z0", "4"])
            .args(["--dy", "0", "--dz", "2.5", "--dx", "4", "--dx-end", "4"])
            .args(["--fidelity", "draft", "--json", "--cache-dir", &cache_arg])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let local: Value = serde_json::from_slice(&out.stdout).unwrap();
        for key in [
            "delta_near_center",
            "delta_near_wall",
            "z_final_near_center",
            "z_final_near_wall",
            "steps",
            "area_drift",
        ] {
            assert_eq!(r["output"][key], local[key], "{key}");
        }
    });
}

#[test]
fn a_killed_worker_loses_its_lease_and_another_finishes_the_job() {
    let dir = scratch("kill-worker");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &["--lease-seconds", "1"]);
    rt().block_on(async {
        let (_, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [400], "seed": [7]}),
        )
        .await;
        let id = created["id"].as_i64().unwrap();
        let mut doomed = worker(&url, "doomed", &[]);
        wait_for(&url, id, 30.0, |v| v["counts"]["leased"] == 1).await;
        doomed.kill9();
        let _rescuer = worker(&url, "rescuer", &["--max-idle", "10"]);
        wait_for(&url, id, 120.0, |v| v["complete"] == true).await;
        let results = get(&url, &format!("/v1/sweeps/{id}/results")).await;
        let rows = results["results"].as_array().unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0]["state"], "done");
        assert_eq!(rows[0]["worker"], "rescuer");
        assert_eq!(metric(&url, "hemoflux_results_total").await, 1.0);
        assert!(
            metric(&url, "hemoflux_crashes_total").await >= 1.0,
            "the crash was not counted"
        );
    });
}

#[test]
fn a_restarted_coordinator_loses_and_duplicates_nothing() {
    let dir = scratch("kill-coordinator");
    let db = dir.join("db.sqlite");
    let port = free_port();
    let (mut c, url) = coordinator(&db, port, &["--lease-seconds", "2"]);
    rt().block_on(async {
        let (_, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [60], "seed": {"from": 1, "to": 12, "step": 1}}),
        )
        .await;
        let id = created["id"].as_i64().unwrap();
        let _w1 = worker(&url, "w1", &["--max-idle", "20"]);
        let _w2 = worker(&url, "w2", &["--max-idle", "20"]);
        wait_for(&url, id, 60.0, |v| {
            v["counts"]["done"].as_i64().unwrap_or(0) >= 2
        })
        .await;
        c.kill9();
        tokio::time::sleep(Duration::from_millis(500)).await;
        let (_c2, url2) = coordinator(&db, port, &["--lease-seconds", "2"]);
        assert_eq!(url, url2);
        let status = wait_for(&url, id, 120.0, |v| v["complete"] == true).await;
        assert_eq!(status["counts"]["done"], 12, "{status}");
        assert_eq!(metric(&url, "hemoflux_results_total").await, 12.0);
        let results = get(&url, &format!("/v1/sweeps/{id}/results")).await;
        let mut ids: Vec<&str> = results["results"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["job_id"].as_str().unwrap())
            .collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), 12);
    });
}

#[test]
fn a_repeated_sweep_is_served_from_the_cache() {
    let dir = scratch("cache");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let sweep = json!({"kind": "probe", "work": [1], "seed": {"from": 0, "to": 0.5, "step": 0.1}});
        let (_, first) = post(&url, "/v1/sweeps", &sweep).await;
        assert_eq!(first["new_jobs"], 6);
        let _w = worker(&url, "w", &["--max-idle", "3"]);
        wait_for(&url, first["id"].as_i64().unwrap(), 30.0, |v| v["complete"] == true).await;
        // The same points, written differently (a list instead of a range, another key order).
        let again = json!({"seed": [0, 0.1, 0.2, 0.30000000000000004, 0.4, 0.5], "work": [1.0], "kind": "probe"});
        let (status, second) = post(&url, "/v1/sweeps", &again).await;
        assert_eq!(status, 201);
        assert_eq!(second["new_jobs"], 0, "{second}");
        assert_eq!(second["cached_jobs"], 6);
        let v = get(&url, &format!("/v1/sweeps/{}", second["id"])).await;
        assert_eq!(v["complete"], true);
        assert_eq!(v["counts"]["done"], 6);
        // Two points of one request that are one job count once, in the answer and in the sweep.
        let (_, repeated) = post(&url, "/v1/sweeps", &json!({"kind": "probe", "work": [1], "seed": [0, -0.0, 7]})).await;
        assert_eq!((repeated["jobs"].as_i64(), repeated["new_jobs"].as_i64(), repeated["cached_jobs"].as_i64()), (Some(2), Some(1), Some(1)), "{repeated}");
        let v = get(&url, &format!("/v1/sweeps/{}", repeated["id"])).await;
        assert_eq!(v["total"], 2, "{v}");
    });
}

#[test]
fn a_job_that_kills_its_worker_fails_after_the_maximum_attempts() {
    let dir = scratch("poison");
    let (_c, url) = coordinator(
        &dir.join("db.sqlite"),
        0,
        &["--lease-seconds", "0.5", "--max-attempts", "3"],
    );
    rt().block_on(async {
        let (_, poison) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [1], "seed": [1], "crash": true}),
        )
        .await;
        let (_, good) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [1], "seed": [2, 3]}),
        )
        .await;
        let (pid, gid) = (poison["id"].as_i64().unwrap(), good["id"].as_i64().unwrap());
        // Workers die on the poison job; keep starting new ones, as a scheduler would.
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut spawned = 0;
        loop {
            let p = get(&url, &format!("/v1/sweeps/{pid}")).await;
            let g = get(&url, &format!("/v1/sweeps/{gid}")).await;
            if p["complete"] == true && g["complete"] == true {
                assert_eq!(p["counts"]["failed"], 1, "{p}");
                assert_eq!(g["counts"]["done"], 2, "{g}");
                break;
            }
            assert!(Instant::now() < deadline, "not finished: {p} {g}");
            let mut w = worker(&url, &format!("w{spawned}"), &["--max-idle", "1"]);
            spawned += 1;
            let _ = w.0.wait();
        }
        assert_eq!(metric(&url, "hemoflux_crashes_total").await, 3.0);
    });
}

/// Every bad request a client can send, at least 60 of them (submissions of every kind, studies,
/// cross-site requests, routes, the worker protocol), is answered with the documented JSON error
/// naming the field, and nothing is stored.
#[test]
fn bad_requests_are_refused_naming_the_field_and_change_nothing() {
    let dir = scratch("bad");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &["--token", "s3cret"]);
    rt().block_on(async {
        let client = reqwest::Client::new();
        let send = |body: String, token: Option<&str>| {
            let mut r = client.post(format!("{url}/v1/sweeps")).header("content-type", "application/json").body(body);
            if let Some(t) = token {
                r = r.bearer_auth(t);
            }
            r.send()
        };
        let collision = |patch: Value| {
            let mut v = json!({"kind": "collision", "pair": "cc", "lz": 12, "ca": [1], "z0": [4], "dy": [0, 0.5], "dz": [1, 2], "fidelity": "draft"});
            for (k, x) in patch.as_object().unwrap() {
                v[k] = x.clone();
            }
            v.to_string()
        };
        let cases: Vec<(&str, String, Option<&str>, u16, &str)> = vec![
            ("malformed JSON", "{\"kind\": \"probe\", ".into(), Some("s3cret"), 422, "body"),
            ("not an object", "[1, 2]".into(), Some("s3cret"), 422, "body"),
            ("unknown kind", json!({"kind": "teleport"}).to_string(), Some("s3cret"), 422, "kind"),
            ("missing kind", json!({"work": [1]}).to_string(), Some("s3cret"), 422, "kind"),
            ("unknown field", collision(json!({"colour": "red"})), Some("s3cret"), 422, "colour"),
            ("missing field", json!({"kind": "lift", "lz": 12, "ca": [1], "fidelity": "draft"}).to_string(), Some("s3cret"), 422, "z0"),
            ("negative lz", collision(json!({"lz": -12})), Some("s3cret"), 422, "lz"),
            ("zero lz", collision(json!({"lz": 0})), Some("s3cret"), 422, "lz"),
            ("NaN as a string", collision(json!({"lz": "NaN"})), Some("s3cret"), 422, "lz"),
            ("NaN token", collision(json!({})).replace("\"lz\":12", "\"lz\":NaN"), Some("s3cret"), 422, "body"),
            ("negative Ca", collision(json!({"ca": [1, -0.5]})), Some("s3cret"), 422, "ca[1]"),
            ("empty axis", collision(json!({"dy": []})), Some("s3cret"), 422, "dy"),
            ("zero range step", collision(json!({"dz": {"from": 1, "to": 2, "step": 0}})), Some("s3cret"), 422, "dz.step"),
            ("z0 inside the wall", collision(json!({"z0": [0.2]})), Some("s3cret"), 422, "z0[0]"),
            ("near-wall body inside the wall", collision(json!({"dz": [3.9]})), Some("s3cret"), 422, "dz[0]"),
            ("pair overlapping at start", collision(json!({"dx": 0.5, "dy": [0], "dz": [0.3]})), Some("s3cret"), 422, "dz[0]"),
            ("dx beyond the box", collision(json!({"dx": 40})), Some("s3cret"), 422, "dx"),
            ("grid over the cap", collision(json!({"ca": {"from": 0.1, "to": 5, "step": 0.01}, "z0": {"from": 2, "to": 5, "step": 0.1}})), Some("s3cret"), 422, "grid"),
            ("unknown pair", collision(json!({"pair": "cx"})), Some("s3cret"), 422, "pair"),
            ("unknown fidelity", collision(json!({"fidelity": "ultra"})), Some("s3cret"), 422, "fidelity"),
            ("sphere diameter on cc", collision(json!({"sphere_diameter_um": 1.0})), Some("s3cret"), 422, "sphere_diameter_um"),
            ("cs without a diameter", collision(json!({"pair": "cs"})), Some("s3cret"), 422, "sphere_diameter_um"),
            ("lift z0 past the centerline", json!({"kind": "lift", "lz": 12, "ca": [1], "z0": [7], "fidelity": "draft"}).to_string(), Some("s3cret"), 422, "z0[0]"),
            ("probe work out of range", json!({"kind": "probe", "work": [0], "seed": [1]}).to_string(), Some("s3cret"), 422, "work[0]"),
            ("repeated key", r#"{"kind": "collision", "pair": "cc", "lz": 12, "ca": [1], "z0": [4], "dy": [0], "dz": [1], "fidelity": "draft", "kind": "probe"}"#.into(), Some("s3cret"), 422, "body"),
            ("repeated nested key", r#"{"kind": "collision", "pair": "cc", "lz": 12, "ca": [1], "z0": [4], "dy": [0], "dz": {"from": 1, "to": 2, "step": 1, "step": 0.5}, "fidelity": "draft"}"#.into(), Some("s3cret"), 422, "dz"),
            ("no token", collision(json!({})), None, 401, "token"),
            ("wrong token", collision(json!({})), Some("guess"), 401, "token"),
            ("oversized body", format!("{{\"kind\": \"probe\", \"work\": [1], \"seed\": [{}1]}}", "0, ".repeat(400_000)), Some("s3cret"), 413, "body"),
        ];
        let cases_len = cases.len();
        for (name, body, token, want, field) in cases {
            let r = send(body, token).await.unwrap();
            let status = r.status().as_u16();
            let text = r.text().await.unwrap();
            assert_eq!(status, want, "{name}: {text}");
            if !field.is_empty() {
                assert!(text.contains(field), "{name}: '{text}' does not name {field}");
            }
            if status == 422 {
                let v: Value = serde_json::from_str(&text).unwrap();
                assert!(v["field"].as_str().is_some_and(|f| f.contains(field) || field == "body"), "{name}: {v}");
            }
        }
        // More of every kind of request, each to its own endpoint: sweeps' phases, stops, lifts,
        // probes, ranges and spheres; studies (the grid's phases among them); the worker protocol.
        let lift = |patch: Value| {
            let mut v = json!({"kind": "lift", "lz": 12, "ca": [1], "z0": [2], "fidelity": "draft"});
            for (k, x) in patch.as_object().unwrap() {
                v[k] = x.clone();
            }
            v.to_string()
        };
        let study = |patch: Value| {
            let mut v = json!({"lz": 12, "ca": 1, "fidelity": "draft", "ht": [0.1, 0.2]});
            for (k, x) in patch.as_object().unwrap() {
                v[k] = x.clone();
            }
            v.to_string()
        };
        let now = now_ms();
        let provenance = json!({"worker": "w", "host": "h", "started_ms": now - 10, "ended_ms": now, "cpu_seconds": 0});
        let (sweeps, studies) = ("/v1/sweeps", "/v1/studies");
        let more: Vec<(&str, &str, String, u16, &str)> = vec![
            ("no phases", sweeps, collision(json!({"phases": 0})), 422, "phases"),
            ("phases over 64", sweeps, collision(json!({"phases": 65})), 422, "phases"),
            ("fractional phases", sweeps, collision(json!({"phases": 2.5})), 422, "phases"),
            ("zero roughness", sweeps, collision(json!({"pair": "pp", "roughness": 0})), 422, "roughness"),
            ("roughness above the platelet", sweeps, collision(json!({"pair": "pp", "roughness": 0.5})), 422, "roughness"),
            ("roughness on cells", sweeps, collision(json!({"roughness": 0.02})), 422, "roughness"),
            ("phases as a string", sweeps, collision(json!({"phases": "8"})), 422, "phases"),
            ("negative phases", sweeps, collision(json!({"phases": -1})), 422, "phases"),
            ("phases with no room for a cell pair's offsets", sweeps, collision(json!({"phases": 8, "dx": 10})), 422, "phases"),
            ("unknown orientation", sweeps, collision(json!({"orientation": "sideways"})), 422, "orientation"),
            ("stop at zero", sweeps, collision(json!({"dx_end": 0})), 422, "dx_end"),
            ("stop beyond the box", sweeps, collision(json!({"dx_end": 40})), 422, "dx_end"),
            ("range running backwards", sweeps, collision(json!({"dz": {"from": 2, "to": 1, "step": 0.5}})), 422, "dz.to"),
            ("negative range step", sweeps, collision(json!({"dz": {"from": 1, "to": 2, "step": -0.5}})), 422, "dz.step"),
            ("sphere too small", sweeps, collision(json!({"pair": "cs", "sphere_diameter_um": 0.1})), 422, "sphere_diameter_um"),
            ("sphere too large", sweeps, collision(json!({"pair": "cs", "sphere_diameter_um": 50})), 422, "sphere_diameter_um"),
            ("Ca not an axis", sweeps, collision(json!({"ca": 1})), 422, "ca"),
            ("channel too tall", sweeps, collision(json!({"lz": 1e6})), 422, "lz"),
            ("priority as a string", sweeps, collision(json!({"priority": "high"})), 422, "priority"),
            ("NaN in an axis", sweeps, collision(json!({"dy": ["NaN"]})), 422, "dy"),
            ("negative lift budget", sweeps, lift(json!({"t_star_max": -1})), 422, "t_star_max"),
            ("no lift budget", sweeps, lift(json!({"t_star_max": 0})), 422, "t_star_max"),
            ("lift without Ca", sweeps, lift(json!({"ca": []})), 422, "ca"),
            ("lift Ca too large", sweeps, lift(json!({"ca": [1e9]})), 422, "ca[0]"),
            ("probe without seeds", sweeps, json!({"kind": "probe", "work": [1], "seed": []}).to_string(), 422, "seed"),
            ("negative probe work", sweeps, json!({"kind": "probe", "work": [-1], "seed": [1]}).to_string(), 422, "work[0]"),
            ("probe crash not a flag", sweeps, json!({"kind": "probe", "work": [1], "seed": [1], "crash": "yes"}).to_string(), 422, "crash"),
            ("study grid without phases", studies, study(json!({"grid": {"phases": 0}})), 422, "grid.phases"),
            ("study grid phases over 64", studies, study(json!({"grid": {"phases": 65}})), 422, "grid.phases"),
            ("study grid roughness negative", studies, study(json!({"grid": {"roughness": -0.01}})), 422, "grid.roughness"),
            ("negative hematocrit", studies, study(json!({"ht": [-0.1]})), 422, "ht[0]"),
            ("no hematocrit", studies, study(json!({"ht": []})), 422, "ht"),
            ("no draws", studies, study(json!({"uncertainty": {"draws": 0}})), 422, "uncertainty.draws"),
            ("too many draws", studies, study(json!({"uncertainty": {"draws": 10001}})), 422, "uncertainty.draws"),
            ("negative draws", studies, study(json!({"uncertainty": {"draws": -5}})), 422, "uncertainty.draws"),
            ("unknown uncertainty field", studies, study(json!({"uncertainty": {"draws": 5, "target": 1}})), 422, "uncertainty.target"),
            ("study channel negative", studies, study(json!({"lz": -1})), 422, "lz"),
            ("study Ca zero", studies, study(json!({"ca": 0})), 422, "ca"),
            ("unknown species", studies, study(json!({"trace": {"species": "leukocyte"}})), 422, "trace.species"),
            ("sphere study without a diameter", studies, study(json!({"trace": {"species": "sphere"}})), 422, "trace"),
            ("sphere study diameter out of range", studies, study(json!({"trace": {"species": "sphere", "diameter_um": 100}})), 422, "trace.diameter_um"),
            ("unknown study field", studies, study(json!({"colour": "red"})), 422, "colour"),
            ("unknown grid field", studies, study(json!({"grid": {"colour": "red"}})), 422, "grid.colour"),
            ("study grid dz empty", studies, study(json!({"grid": {"dz": []}})), 422, "grid.dz"),
            ("study lift inside the wall", studies, study(json!({"grid": {"lift_z0": [0.1]}})), 422, "grid.lift_z0[0]"),
            ("study repeated key", studies, r#"{"lz": 12, "ca": 1, "fidelity": "draft", "ht": [0.1], "lz": 6}"#.into(), 422, "body"),
            ("worker name with a newline", "/v1/worker/lease", json!({"worker": "a\nb", "host": "h"}).to_string(), 422, "worker"),
            ("heartbeat without a token", "/v1/worker/heartbeat", json!({"job_id": "x"}).to_string(), 422, "lease_token"),
            ("heartbeat for no lease", "/v1/worker/heartbeat", json!({"job_id": "x", "lease_token": "t"}).to_string(), 409, ""),
            ("result for no lease", "/v1/worker/complete", json!({"job_id": "x", "lease_token": "t", "output": {}, "provenance": provenance}).to_string(), 409, ""),
            ("failure without retryable", "/v1/worker/fail", json!({"job_id": "x", "lease_token": "t", "message": "m"}).to_string(), 422, "retryable"),
            ("release with a repeated key", "/v1/worker/release", r#"{"job_id": "x", "lease_token": "t", "job_id": "y"}"#.into(), 422, "body"),
            ("cancel of no sweep", "/v1/sweeps/99/cancel", "{}".into(), 404, ""),
            ("retry of no sweep", "/v1/sweeps/99/retry", "{}".into(), 404, ""),
        ];
        let refusals = cases_len + more.len();
        for (name, path, body, want, field) in more {
            let r = client.post(format!("{url}{path}")).header("content-type", "application/json").bearer_auth("s3cret").body(body).send().await.unwrap();
            let status = r.status().as_u16();
            let v: Value = r.json().await.unwrap_or(Value::Null);
            assert_eq!(status, want, "{name}: {v}");
            assert!(v["error"].is_string(), "{name}: {v}");
            if status == 422 {
                assert_eq!(v["field"], field, "{name}: {v}");
            }
        }
        // Cross-site requests: a body a page may send without a preflight (text/plain, a form, none
        // declared) is refused before anything else, as are another site's Origin and a Host that is
        // not the coordinator's own (DNS rebinding), for reads too.
        let sweep = collision(json!({}));
        let host = url.trim_start_matches("http://").to_string();
        let raw = |method: reqwest::Method, path: &str, headers: Vec<(&str, String)>, body: String| {
            let mut r = client.request(method, format!("{url}{path}")).bearer_auth("s3cret").body(body);
            for (k, v) in headers {
                r = r.header(k, v);
            }
            r.send()
        };
        let method = reqwest::Method::POST;
        /// (case, method, path, headers, status, the field the error names)
        type Cross<'a> = (&'a str, reqwest::Method, &'a str, Vec<(&'a str, String)>, u16, &'a str);
        let cross: Vec<Cross> = vec![
            ("text/plain body", method.clone(), "/v1/sweeps", vec![("content-type", "text/plain".into())], 415, "Content-Type"),
            ("no content type", method.clone(), "/v1/sweeps", vec![], 415, "Content-Type"),
            ("form-encoded cancel", method.clone(), "/v1/sweeps/1/cancel", vec![("content-type", "application/x-www-form-urlencoded".into())], 415, "Content-Type"),
            ("another site's origin", method.clone(), "/v1/sweeps", vec![("content-type", "application/json".into()), ("origin", "http://evil.example".into())], 403, "Origin"),
            ("a foreign host", method.clone(), "/v1/sweeps", vec![("content-type", "application/json".into()), ("host", "evil.example".into())], 403, "Host"),
            ("a rebound read", reqwest::Method::GET, "/v1/sweeps/1", vec![("host", format!("evil.example:{}", host.rsplit(':').next().unwrap()))], 403, "Host"),
        ];
        let cross_len = cross.len();
        for (name, method, path, headers, want, field) in cross {
            let r = raw(method, path, headers, sweep.clone()).await.unwrap();
            let status = r.status().as_u16();
            let v: Value = r.json().await.unwrap_or(Value::Null);
            assert_eq!(status, want, "{name}: {v}");
            assert_eq!(v["field"], field, "{name}: {v}");
        }
        // Unknown routes and wrong methods answer the documented JSON error; the bearer scheme is
        // case-insensitive.
        for (method, path, want) in [(reqwest::Method::GET, "/v1/nowhere", 404), (reqwest::Method::DELETE, "/v1/sweeps", 405)] {
            let r = client.request(method, format!("{url}{path}")).send().await.unwrap();
            assert_eq!(r.status().as_u16(), want, "{path}");
            let v: Value = r.json().await.unwrap();
            assert!(v["error"].is_string(), "{path}: {v}");
        }
        let lower = client.post(format!("{url}/v1/worker/lease")).header("authorization", "bearer s3cret").json(&json!({"worker": "w", "host": "h"})).send().await.unwrap();
        assert_eq!(lower.status().as_u16(), 204, "lower-case scheme refused");
        // The coordinator's own origin may read.
        let own = raw(reqwest::Method::GET, "/healthz", vec![("origin", format!("http://{host}"))], String::new()).await.unwrap();
        assert_eq!(own.status().as_u16(), 200);
        // A repeated key is named in the reason, wherever it is.
        let text = send(r#"{"kind": "lift", "lz": 12, "ca": [1], "z0": [2], "fidelity": "draft", "kind": "probe"}"#.into(), Some("s3cret")).await.unwrap().text().await.unwrap();
        assert!(text.contains("duplicate key `kind`"), "{text}");
        // Every refusal above, the cross-site and route ones with them, and the worker's without a
        // token below.
        let refusals = refusals + cross_len + 2 + 1;
        assert!(refusals >= 60, "{refusals} refusals");
        // Nothing was stored: no sweep, no study, no job.
        assert_eq!(reqwest::get(format!("{url}/v1/sweeps/1")).await.unwrap().status().as_u16(), 404);
        assert_eq!(reqwest::get(format!("{url}/v1/studies/1")).await.unwrap().status().as_u16(), 404);
        for state in ["queued", "leased", "done", "failed", "cancelled"] {
            assert_eq!(metric(&url, &format!("hemoflux_jobs{{state=\"{state}\"}}")).await, 0.0);
        }
        // The worker protocol wants the token as well.
        let (status, _) = post(&url, "/v1/worker/lease", &json!({"worker": "w", "host": "h"})).await;
        assert_eq!(status, 401);
    });
}

#[test]
fn the_worker_protocol_survives_load_without_duplicates_or_loss() {
    let dir = scratch("load");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let (status, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [1e-6], "seed": {"from": 0, "to": 4999, "step": 1}}),
        )
        .await;
        assert_eq!(status, 201, "{created}");
        assert_eq!(created["new_jobs"], 5000);
        let report = hemoflux_server::load::drive(&url, None, 8).await.unwrap();
        let mut ids = report.job_ids.clone();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(report.cycles, 5000, "lost cycles");
        assert_eq!(ids.len(), 5000, "a job was handed out twice");
        let v = get(&url, &format!("/v1/sweeps/{}", created["id"])).await;
        assert_eq!(v["counts"]["done"], 5000, "{v}");
        assert_eq!(metric(&url, "hemoflux_results_total").await, 5000.0);
        eprintln!(
            "load: {} cycles in {:.2} s: {:.0} cycles/s, p50 {:.2} ms, p99 {:.2} ms (debug build)",
            report.cycles,
            report.seconds,
            report.throughput(),
            1e3 * report.quantile(0.5),
            1e3 * report.quantile(0.99)
        );
    });
}

#[test]
fn sigterm_lets_the_running_job_finish_under_heartbeats() {
    let dir = scratch("sigterm");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &["--lease-seconds", "1"]);
    rt().block_on(async {
        // About 3 s of work against a 1 s lease: only heartbeats keep it alive.
        let (_, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [300], "seed": [5]}),
        )
        .await;
        let id = created["id"].as_i64().unwrap();
        let mut w = worker(&url, "draining", &[]);
        wait_for(&url, id, 30.0, |v| v["counts"]["leased"] == 1).await;
        let pid = w.0.id().to_string();
        assert!(Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success());
        let status = w.0.wait().unwrap();
        assert!(status.success(), "worker exited with {status}");
        let v = get(&url, &format!("/v1/sweeps/{id}")).await;
        assert_eq!(v["counts"]["done"], 1, "{v}");
        assert_eq!(metric(&url, "hemoflux_crashes_total").await, 0.0);
    });
}

#[test]
fn a_late_result_is_kept_only_while_the_point_is_not_done() {
    let dir = scratch("late");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &["--lease-seconds", "0.3"]);
    rt().block_on(async {
        let (_, created) = post(&url, "/v1/sweeps", &json!({"kind": "probe", "work": [1], "seed": [9]})).await;
        let id = created["id"].as_i64().unwrap();
        let lease = |w: &'static str| {
            let url = url.clone();
            async move {
                let (status, l) = post(&url, "/v1/worker/lease", &json!({"worker": w, "host": "test"})).await;
                assert_eq!(status, 200, "{l}");
                l
            }
        };
        let complete = |l: &Value, w: &str| {
            let body = json!({
                "job_id": l["job_id"], "lease_token": l["lease_token"], "output": {"by": w},
                "provenance": {"worker": w, "host": "test", "started_ms": now_ms(), "ended_ms": now_ms(), "cpu_seconds": 0.0},
            });
            let url = url.clone();
            async move { post(&url, "/v1/worker/complete", &body).await }
        };
        let first = lease("slow").await;
        tokio::time::sleep(Duration::from_millis(600)).await;
        // The first lease expired: its heartbeat is refused and the job goes to another worker.
        let (hb, _) = post(&url, "/v1/worker/heartbeat", &json!({"job_id": first["job_id"], "lease_token": first["lease_token"]})).await;
        assert_eq!(hb, 409);
        let second = lease("fast").await;
        assert_eq!(second["job_id"], first["job_id"]);
        assert_eq!(second["attempt"], 2);
        // The presumed-dead worker reports first: the point is not done, so its result is kept.
        let (s1, _) = complete(&first, "slow").await;
        assert_eq!(s1, 200);
        // The current lease's result comes second and is refused: the point is done.
        let (s2, body) = complete(&second, "fast").await;
        assert_eq!(s2, 409, "{body}");
        // A token never issued for this job is refused too.
        let forged = json!({"job_id": first["job_id"], "lease_token": "0123456789abcdef0123456789abcdef"});
        let (s3, _) = complete(&forged, "forger").await;
        assert_eq!(s3, 409);
        let results = get(&url, &format!("/v1/sweeps/{id}/results")).await;
        assert_eq!(results["results"][0]["output"]["by"], "slow");
        assert_eq!(metric(&url, "hemoflux_results_total").await, 1.0);
        assert_eq!(metric(&url, "hemoflux_crashes_total").await, 1.0);
    });
}

#[test]
fn cancel_and_retry_move_a_sweeps_jobs() {
    let dir = scratch("cancel");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let (_, a) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [1], "seed": [1, 2, 3]}),
        )
        .await;
        // A second sweep shares seed 3: cancelling the first must not cancel that job.
        let (_, b) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [1], "seed": [3, 4]}),
        )
        .await;
        let (ida, idb) = (a["id"].as_i64().unwrap(), b["id"].as_i64().unwrap());
        let (status, cancelled) = post(&url, &format!("/v1/sweeps/{ida}/cancel"), &json!({})).await;
        assert_eq!(status, 200);
        assert_eq!(cancelled["cancelled_jobs"], 2, "{cancelled}");
        let v = get(&url, &format!("/v1/sweeps/{ida}")).await;
        assert_eq!(v["counts"]["cancelled"], 2);
        assert_eq!(v["counts"]["queued"], 1);
        let _w = worker(&url, "w", &["--max-idle", "2"]);
        wait_for(&url, idb, 30.0, |v| v["complete"] == true).await;
        let (status, retried) = post(&url, &format!("/v1/sweeps/{ida}/retry"), &json!({})).await;
        assert_eq!(status, 200);
        assert_eq!(retried["requeued_jobs"], 2);
        let _w2 = worker(&url, "w2", &["--max-idle", "2"]);
        let v = wait_for(&url, ida, 30.0, |v| v["complete"] == true).await;
        assert_eq!(v["counts"]["done"], 3, "{v}");
        assert_eq!(
            reqwest::get(format!("{url}/v1/sweeps/99"))
                .await
                .unwrap()
                .status()
                .as_u16(),
            404
        );
    });
}

/// Sweeps and studies are listed a page at a time (`GET /v1/sweeps`, `GET /v1/studies`, `hemoflux
/// list`): in submission order, each entry once across the pages, `next` the following page's
/// offset and null at the end, each entry's jobs per state; a bad page is refused naming the field.
#[test]
fn sweeps_and_studies_are_listed_a_page_at_a_time() {
    let dir = scratch("list");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let empty = get(&url, "/v1/sweeps").await;
        assert_eq!(
            (&empty["total"], &empty["next"], &empty["sweeps"]),
            (&json!(0), &Value::Null, &json!([])),
            "{empty}"
        );
        for k in 1..=25 {
            let seeds: Vec<i64> = (1..=k % 4 + 1).collect();
            let (status, _) = post(
                &url,
                "/v1/sweeps",
                &json!({"kind": "probe", "work": [1], "seed": seeds}),
            )
            .await;
            assert_eq!(status, 201);
        }
        let study = json!({
            "lz": 12, "ca": 1, "fidelity": "draft", "ht": [0.1],
            "grid": {"lift_z0": [2], "t_star_max": 8, "z0": [4], "dy": [0], "dz": [2.5], "dx": 4, "dx_end": 4}
        });
        let (status, created) = post(&url, "/v1/studies", &study).await;
        assert_eq!(status, 201, "{created}");
        let mut seen = Vec::new();
        let mut offset = Some(0);
        while let Some(o) = offset {
            let page = get(&url, &format!("/v1/sweeps?offset={o}&limit=10")).await;
            assert_eq!(page["total"], 27, "25 sweeps and the study's two");
            assert_eq!((&page["offset"], &page["limit"]), (&json!(o), &json!(10)));
            for s in page["sweeps"].as_array().unwrap() {
                let counts = &s["counts"];
                let sum: i64 = ["queued", "leased", "done", "failed", "cancelled"]
                    .iter()
                    .map(|k| counts[*k].as_i64().unwrap())
                    .sum();
                assert_eq!(s["total"], sum, "{s}");
                seen.push((s["id"].as_i64().unwrap(), s["kind"].clone(), sum));
            }
            offset = page["next"].as_i64();
        }
        let ids: Vec<i64> = seen.iter().map(|s| s.0).collect();
        assert_eq!(ids, (1..=27).collect::<Vec<_>>(), "each once, in order");
        for (id, kind, jobs) in &seen[..25] {
            assert_eq!((kind, *jobs), (&json!("probe"), id % 4 + 1), "sweep {id}");
        }
        assert_eq!((&seen[25].1, &seen[26].1), (&json!("lift"), &json!("collision")));
        let studies = get(&url, "/v1/studies").await;
        assert_eq!(studies["total"], 1, "{studies}");
        let listed = &studies["studies"][0];
        assert_eq!(listed["id"], created["id"]);
        assert_eq!(listed["state"], "running");
        assert_eq!((&listed["total"], &listed["counts"]["queued"]), (&json!(2), &json!(2)));
        assert_eq!(listed["request"]["lz"], 12.0);
        for (query, field) in [
            ("limit=0", "limit"),
            ("limit=1001", "limit"),
            ("limit=ten", "limit"),
            ("offset=-1", "offset"),
            ("format=csv", "format"),
        ] {
            for what in ["sweeps", "studies"] {
                let r = reqwest::get(format!("{url}/v1/{what}?{query}")).await.unwrap();
                assert_eq!(r.status().as_u16(), 422, "{what}?{query}");
                let v: Value = r.json().await.unwrap();
                assert_eq!(v["field"], field, "{what}?{query}: {v}");
            }
        }
    });
    let table = cli(
        &[
            "list", "sweeps", "--offset", "20", "--limit", "10", "--server", &url,
        ],
        0,
    );
    let lines: Vec<&str> = table.lines().collect();
    assert!(lines[0].starts_with("id  kind"), "{table}");
    assert_eq!(lines.len(), 1 + 7 + 1, "{table}");
    assert!(lines[1].starts_with("21 "), "{table}");
    assert_eq!(lines[8], "7 of 27 sweeps from offset 20", "{table}");
    let first = cli(&["list", "sweeps", "--limit", "10", "--server", &url], 0);
    assert!(
        first.ends_with("10 of 27 sweeps from offset 0; the next page: --offset 10\n"),
        "{first}"
    );
    let studies = cli(&["list", "studies", "--json", "--server", &url], 0);
    let v: Value = serde_json::from_str(&studies).unwrap();
    assert_eq!(v["studies"][0]["state"], "running");
    let refused = cli(&["list", "sweeps", "--limit", "0", "--server", &url], 2);
    assert!(refused.contains("limit"), "{refused}");
    cli(&["list", "tables", "--server", &url], 2);
}

/// A thousand jobs listed a page at a time (`GET /v1/jobs`, `hemoflux list jobs`): every job once
/// across the pages in creation order, filtered by state, each with a readable label; a bad state is
/// refused naming it.
#[test]
fn a_thousand_jobs_are_listed_a_page_at_a_time() {
    let dir = scratch("jobs");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let (status, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [1], "seed": {"from": 1, "to": 1000, "step": 1}}),
        )
        .await;
        assert_eq!((status, &created["jobs"]), (201, &json!(1000)), "{created}");
        let whole = get(&url, "/v1/jobs?limit=1000").await;
        assert_eq!(
            (&whole["total"], &whole["next"]),
            (&json!(1000), &Value::Null)
        );
        let mut ids = Vec::new();
        let mut offset = Some(0);
        let mut pages = 0;
        while let Some(o) = offset {
            let page = get(&url, &format!("/v1/jobs?state=queued&offset={o}&limit=300")).await;
            assert_eq!(page["total"], 1000, "{o}");
            for j in page["jobs"].as_array().unwrap() {
                assert_eq!(j["state"], "queued");
                let seed = j["spec"]["seed"].as_f64().unwrap();
                assert_eq!(j["label"], format!("probe work=1.0 seed={seed:?}"), "{j}");
                ids.push(j["id"].as_str().unwrap().to_string());
            }
            offset = page["next"].as_i64();
            pages += 1;
        }
        assert_eq!(pages, 4);
        let listed: Vec<String> = whole["jobs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j["id"].as_str().unwrap().to_string())
            .collect();
        assert_eq!(ids, listed, "the pages hold the whole list, in order");
        let mut distinct = ids.clone();
        distinct.sort();
        distinct.dedup();
        assert_eq!(distinct.len(), 1000);
        let done = get(&url, "/v1/jobs?state=done").await;
        assert_eq!((&done["total"], &done["jobs"]), (&json!(0), &json!([])));
        let r = reqwest::get(format!("{url}/v1/jobs?state=running"))
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 422);
        assert_eq!(r.json::<Value>().await.unwrap()["field"], "state");
    });
    let table = cli(
        &[
            "list", "jobs", "--state", "queued", "--offset", "998", "--server", &url,
        ],
        0,
    );
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 1 + 2 + 1, "{table}");
    assert!(
        lines[1].contains(" queued ") && lines[1].contains("probe work=1.0 seed="),
        "{table}"
    );
    assert_eq!(lines[3], "2 of 1000 jobs from offset 998");
    let refused = cli(&["list", "sweeps", "--state", "done", "--server", &url], 2);
    assert!(refused.contains("state"), "{refused}");
}

/// A study with no worker says so; `hemoflux cancel` and `hemoflux retry` move a study's and a
/// sweep's jobs through the live coordinator; `GET /v1/workers` (and `hemoflux list workers`) shows
/// a worker busy with its job, then idle.
#[test]
fn workers_are_listed_and_cancel_and_retry_work_from_the_command_line() {
    let dir = scratch("workers");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    let study = json!({
        "lz": 12, "ca": 1, "fidelity": "draft", "ht": [0.1],
        "grid": {"lift_z0": [2], "t_star_max": 8, "z0": [4], "dy": [0], "dz": [2.5], "dx": 4, "dx_end": 4}
    });
    let id = rt().block_on(async {
        let (status, created) = post(&url, "/v1/studies", &study).await;
        assert_eq!(status, 201, "{created}");
        let id = created["id"].as_i64().unwrap();
        let v = get(&url, &format!("/v1/studies/{id}")).await;
        assert_eq!(v["live_workers"], 0, "{v}");
        assert!(
            v["hint"].as_str().unwrap_or_default().contains("no worker"),
            "{v}"
        );
        id
    });
    let sid = id.to_string();
    let cancelled: Value =
        serde_json::from_str(&cli(&["cancel", "study", &sid, "--server", &url], 0)).unwrap();
    assert_eq!(cancelled["cancelled_jobs"], 2, "{cancelled}");
    let ended = rt().block_on(study_end(&url, id, 30.0));
    assert_eq!(ended["state"], "cancelled", "{ended}");
    let watched = cli(&["watch", &sid, "--server", &url], 1);
    assert!(watched.contains("is cancelled"), "{watched}");
    let again = cli(&["cancel", "study", &sid, "--server", &url], 2);
    assert!(again.contains("only a running study"), "{again}");
    let retried: Value =
        serde_json::from_str(&cli(&["retry", "study", &sid, "--server", &url], 0)).unwrap();
    assert_eq!(retried["requeued_jobs"], 2, "{retried}");
    cli(&["cancel", "study", &sid, "--server", &url], 0);
    let missing = cli(&["retry", "sweep", "99", "--server", &url], 2);
    assert!(missing.contains("sweep 99"), "{missing}");
    rt().block_on(async {
        let (_, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [300], "seed": [1]}),
        )
        .await;
        let sweep = created["id"].as_i64().unwrap();
        let _w = worker(&url, "w1", &["--max-idle", "60"]);
        wait_for(&url, sweep, 30.0, |v| v["counts"]["leased"] == 1).await;
        let listed = get(&url, "/v1/workers").await;
        assert_eq!(listed["busy"], 1, "{listed}");
        let w = &listed["workers"][0];
        assert_eq!(
            (&w["name"], &w["state"]),
            (&json!("w1"), &json!("busy")),
            "{listed}"
        );
        assert!(
            w["job"].is_string() && w["lease_expires_ms"].is_i64(),
            "{listed}"
        );
        let table = cli(&["list", "workers", "--server", &url], 0);
        assert!(
            table
                .lines()
                .any(|l| l.starts_with("w1 ") && l.contains(" busy ")),
            "{table}"
        );
        assert!(table.ends_with("1 busy, 0 idle, 0 silent\n"), "{table}");
        wait_for(&url, sweep, 120.0, |v| v["complete"] == true).await;
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let listed = get(&url, "/v1/workers").await;
            if listed["idle"] == 1 {
                assert_eq!(listed["workers"][0]["job"], Value::Null, "{listed}");
                break;
            }
            assert!(Instant::now() < deadline, "not idle: {listed}");
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        let c: Value = serde_json::from_str(&cli(
            &["cancel", "sweep", &sweep.to_string(), "--server", &url],
            0,
        ))
        .unwrap();
        assert_eq!(c["cancelled_jobs"], 0, "done jobs are not cancelled: {c}");
    });
}

/// Polls a study until it has ended (any state but `running`) or the deadline passes.
async fn study_end(url: &str, study: i64, secs: f64) -> Value {
    let deadline = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        if let Ok(r) = reqwest::get(format!("{url}/v1/studies/{study}")).await {
            if let Ok(v) = r.json::<Value>().await {
                if v["state"].as_str().is_some_and(|s| s != "running") {
                    return v;
                }
            }
        }
        assert!(
            Instant::now() < deadline,
            "study {study} did not end in {secs} s"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// An adaptive study with real processes, the coordinator killed (kill -9) while a refinement
/// round's job runs and restarted on the same file: the study finishes its rounds (two promotions
/// of the cc entry's release phases, one per round, then its budget is spent), every round is
/// reported once, no job is leased twice, and the profiles are solved once. Bad targets are
/// refused naming the field, nothing stored.
#[test]
fn an_adaptive_study_survives_a_coordinator_kill_mid_refinement() {
    let dir = scratch("adaptive");
    let db = dir.join("db.sqlite");
    let port = free_port();
    let (mut c, url) = coordinator(&db, port, &["--lease-seconds", "2"]);
    let study = json!({
        "lz": 12, "ca": 1, "fidelity": "draft", "ht": [0.1, 0.2], "d_bar": 0.05,
        "uncertainty": {"draws": 10},
        "grid": {"lift_z0": [2], "t_star_max": 8, "z0": [4], "dy": [0], "dz": [2.5], "dx": 4, "dx_end": 4},
        "target": {"quantity": "cfl_thickness_um", "tolerance": 1e-6, "budget_jobs": 2,
                   "per_round": 1, "promote": "phases"}
    });
    rt().block_on(async {
        for (key, value, field) in [
            ("tolerance", json!(0), "target.tolerance"),
            ("tolerance", json!(-0.1), "target.tolerance"),
            ("budget_jobs", json!(0), "target.budget_jobs"),
            ("budget_jobs", json!(1001), "target.budget_jobs"),
            ("per_round", json!(0), "target.per_round"),
            ("quantity", json!("platelet_happiness"), "target.quantity"),
            ("promote", json!("hope"), "target.promote"),
            ("colour", json!("red"), "target.colour"),
        ] {
            let mut bad = study.clone();
            bad["target"][key] = value;
            let (status, answer) = post(&url, "/v1/studies", &bad).await;
            assert_eq!(status, 422, "{field}: {answer}");
            assert_eq!(answer["field"], field, "{answer}");
        }
        let missing = reqwest::get(format!("{url}/v1/studies/1")).await.unwrap();
        assert_eq!(missing.status().as_u16(), 404, "no study was stored");

        let (status, created) = post(&url, "/v1/studies", &study).await;
        assert_eq!(status, 201, "{created}");
        let id = created["id"].as_i64().unwrap();
        let _w = worker(&url, "w1", &["--max-idle", "120"]);
        // The grid's two jobs, then round 0's report and its promoted job running.
        let deadline = Instant::now() + Duration::from_secs(300);
        loop {
            let v = get(&url, &format!("/v1/studies/{id}")).await;
            let rounds = v["adaptive"]["rounds"].as_array().map_or(0, Vec::len);
            if rounds == 1 && v["counts"]["leased"] == 1 {
                assert_eq!(v["total"], 3, "{v}");
                break;
            }
            assert_eq!(v["state"], "running", "{v}");
            assert!(Instant::now() < deadline, "no refinement ran: {v}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        c.kill9();
        tokio::time::sleep(Duration::from_millis(500)).await;
        let (_c2, url2) = coordinator(&db, port, &["--lease-seconds", "2"]);
        assert_eq!(url, url2);
        let end = study_end(&url, id, 600.0).await;
        assert_eq!(end["state"], "done", "{end}");
        assert_eq!(end["solves"], 1, "{end}");
        let adaptive = &end["adaptive"];
        assert_eq!(adaptive["stopped"], "budget spent", "{adaptive}");
        assert_eq!(adaptive["promoted_jobs"], 2, "{adaptive}");
        let rounds = adaptive["rounds"].as_array().unwrap();
        let numbers: Vec<i64> = rounds
            .iter()
            .map(|r| r["round"].as_i64().unwrap())
            .collect();
        assert_eq!(numbers, [0, 1, 2], "{adaptive}");
        // Each promotion is the cc entry's next phase at the draft tier (a lift has no phases).
        for (k, round) in rounds[..2].iter().enumerate() {
            let p = &round["promoted"][0];
            assert_eq!(p["spec"]["phase"], k + 1, "{round}");
            assert_eq!(p["spec"]["fidelity"], "draft", "{round}");
            assert!(round["half_width"].as_f64().unwrap() > 0.0, "{round}");
        }
        assert_eq!(end["total"], 4, "{end}");
        assert_eq!(metric(&url, "hemoflux_results_total").await, 4.0);
        let jobs = get(&url, "/v1/jobs?limit=100").await;
        let jobs = jobs["jobs"].as_array().unwrap();
        assert_eq!(jobs.len(), 4);
        for j in jobs {
            assert_eq!(
                (j["state"].as_str(), j["attempts"].as_i64()),
                (Some("done"), Some(1)),
                "{j}"
            );
        }
        // `hemoflux watch --out` keeps the rounds beside the profiles.
        let watched = dir.join("watched");
        cli(
            &[
                "watch",
                &id.to_string(),
                "--out",
                watched.to_str().unwrap(),
                "--server",
                &url,
            ],
            0,
        );
        let summary: Value =
            serde_json::from_str(&std::fs::read_to_string(watched.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary["adaptive"]["rounds"], adaptive["rounds"]);
        let svg = std::fs::read_to_string(watched.join("profile.svg")).unwrap();
        assert!(
            svg.contains("draft tier, inputs promoted where its target needs"),
            "{svg}"
        );
        // Restarted once more, nothing is solved or run again.
        drop(_c2);
        let (_c3, _) = coordinator(&db, port, &["--lease-seconds", "2"]);
        tokio::time::sleep(Duration::from_secs(3)).await;
        let again = get(&url, &format!("/v1/studies/{id}")).await;
        assert_eq!(
            (again["solves"].as_i64(), again["total"].as_i64()),
            (Some(1), Some(4))
        );
    });
    let _ = std::fs::remove_dir_all(&dir);
}

/// A study end to end with real processes: bad studies are refused naming the field with nothing
/// stored; a study's real lift and collision jobs run in two workers while the coordinator is killed
/// (kill -9) and restarted on the same file; the profiles are solved exactly once (and not again after
/// another restart); its profile is served as JSON, CSV and SVG; the same study submitted again runs
/// nothing and is solved from the stored results alone, to the same profile. The numbers are not a
/// prediction (a lift run to t* = 8 and one quick collision): they exercise the service. At numerics
/// revision 3 a draft lift to t* = 6 fits α = −0.36 (the fit's ridge over so short a rise), which the
/// theory refuses; to t* = 8 it fits (0.078, 1.10).
#[test]
fn a_study_is_solved_exactly_once_across_a_coordinator_restart() {
    let dir = scratch("study");
    let db = dir.join("db.sqlite");
    let port = free_port();
    let (mut c, url) = coordinator(&db, port, &["--lease-seconds", "2"]);
    let study = json!({
        "lz": 12, "ca": 1, "fidelity": "draft", "ht": [0.1, 0.2], "d_bar": 0.05,
        "grid": {"lift_z0": [2], "t_star_max": 8, "z0": [4], "dy": [0], "dz": [2.5], "dx": 4, "dx_end": 4}
    });
    rt().block_on(async {
        let with = |k: &str, v: Value| {
            let mut s = study.clone();
            match k.split_once('.') {
                Some((a, b)) => s[a][b] = v,
                None => s[k] = v,
            }
            s
        };
        for (body, field) in [
            (with("ht", json!([0.1, 1.2])), "ht[1]"),
            (with("ht", json!([])), "ht"),
            (with("lz", json!(-12)), "lz"),
            (with("d_bar", json!(-1)), "d_bar"),
            (
                with("trace", json!({"species": "sphere", "diameter_um": 0.2})),
                "trace.diameter_um",
            ),
            (with("trace", json!({"species": "blood"})), "trace"),
            (with("grid.dz", json!([-1])), "grid.dz[0]"),
            (with("grid.lift_z0", json!([0.1])), "grid.lift_z0[0]"),
            (with("grid.z0", json!([0.3])), "grid"),
            (with("colour", json!("red")), "colour"),
        ] {
            let (status, answer) = post(&url, "/v1/studies", &body).await;
            assert_eq!(status, 422, "{field}: {answer}");
            assert!(
                answer["field"]
                    .as_str()
                    .unwrap_or_default()
                    .starts_with(field),
                "{field}: {answer}"
            );
        }
        let missing = reqwest::get(format!("{url}/v1/studies/1")).await.unwrap();
        assert_eq!(missing.status().as_u16(), 404, "no study was stored");
        assert_eq!(metric(&url, "hemoflux_jobs{state=\"queued\"}").await, 0.0);

        let (status, created) = post(&url, "/v1/studies", &study).await;
        assert_eq!(status, 201, "{created}");
        assert_eq!(
            (created["jobs"].as_i64(), created["new_jobs"].as_i64()),
            (Some(2), Some(2))
        );
        let id = created["id"].as_i64().unwrap();
        let _w1 = worker(&url, "w1", &["--max-idle", "60"]);
        let _w2 = worker(&url, "w2", &["--max-idle", "60"]);
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let v = get(&url, &format!("/v1/studies/{id}")).await;
            if v["counts"]["leased"].as_i64() == Some(2) {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "both jobs never ran at once: {v}"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        c.kill9();
        tokio::time::sleep(Duration::from_millis(500)).await;
        let (c2, url2) = coordinator(&db, port, &["--lease-seconds", "2"]);
        assert_eq!(url, url2);
        let end = study_end(&url, id, 900.0).await;
        assert_eq!(end["state"], "done", "{end}");
        assert_eq!(end["solves"], 1, "{end}");
        assert_eq!(metric(&url, "hemoflux_results_total").await, 2.0);
        let summaries = end["summaries"].as_array().unwrap();
        assert_eq!(summaries.len(), 2);
        for s in summaries {
            let l = s["cfl_thickness_a"].as_f64().unwrap();
            assert!(l.is_finite() && l > 0.0, "{s}");
        }
        let profile = get(&url, &format!("/v1/studies/{id}/profile")).await;
        let curves = profile["curves"].as_array().unwrap();
        assert_eq!(curves.len(), 2);
        assert!(curves[0]["phi_c"]
            .as_array()
            .unwrap()
            .iter()
            .all(|v| v.as_f64().is_some_and(f64::is_finite)));
        let text = |format: &'static str| {
            let url = url.clone();
            async move {
                reqwest::get(format!("{url}/v1/studies/{id}/profile?format={format}"))
                    .await
                    .unwrap()
                    .text()
                    .await
                    .unwrap()
            }
        };
        assert!(text("csv").await.starts_with("ht,z_a,z_um,phi_c\n"));
        assert!(text("svg").await.starts_with("<svg"));
        // `hemoflux watch` on the ended study writes what `hemoflux study --out` writes.
        let watched = dir.join("watched");
        let said = cli(
            &["watch", &id.to_string(), "--out", watched.to_str().unwrap(), "--server", &url],
            0,
        );
        assert!(said.contains("wrote"), "{said}");
        assert_eq!(
            std::fs::read_to_string(watched.join("profile.csv")).unwrap(),
            text("csv").await
        );
        // The study's lift run drawn beside its profiles.
        let lift = std::fs::read_to_string(watched.join("lift.svg")).unwrap();
        assert!(lift.contains("the lift run") && lift.contains("seed eq. 12"), "{lift}");
        let input = get(&url, &format!("/v1/studies/{id}/input")).await;
        assert_eq!(input["lift"]["kind"], "power_law", "{input}");
        // The stored collisions as a table: here exactly the study's.
        let cached = get(
            &url,
            "/v1/tables/cc?lz=12&ca=1&fidelity=draft&dx=4&dx_end=4",
        )
        .await;
        assert_eq!(cached["table"], input["tables"]["cc"], "{cached}");
        let none = reqwest::get(format!("{url}/v1/tables/cc?lz=12&ca=1&fidelity=draft"))
            .await
            .unwrap();
        assert_eq!(none.status().as_u16(), 404, "nothing stored at dx = 8");
        // Only the cells' release the query names: the study's were released rolling.
        let rolling = get(
            &url,
            "/v1/tables/cc?lz=12&ca=1&fidelity=draft&dx=4&dx_end=4&orientation=vorticity",
        )
        .await;
        assert_eq!(rolling["table"], cached["table"], "{rolling}");
        for (orientation, code) in [("wall-normal", 404), ("sideways", 422)] {
            let answer = reqwest::get(format!(
                "{url}/v1/tables/cc?lz=12&ca=1&fidelity=draft&dx=4&dx_end=4&orientation={orientation}"
            ))
            .await
            .unwrap();
            assert_eq!(answer.status().as_u16(), code, "{orientation}");
        }
        let bad = reqwest::get(format!("{url}/v1/tables/cs?lz=12&ca=1&fidelity=draft"))
            .await
            .unwrap();
        assert_eq!(bad.status().as_u16(), 422);

        // Another restart does not solve it again.
        drop(c2);
        let (_c3, _) = coordinator(&db, port, &["--lease-seconds", "2"]);
        tokio::time::sleep(Duration::from_secs(3)).await;
        let again = get(&url, &format!("/v1/studies/{id}")).await;
        assert_eq!(
            (again["state"].as_str(), again["solves"].as_i64()),
            (Some("done"), Some(1))
        );

        // The same study again: every job from the store, solved at once, the same profile.
        let (status, second) = post(&url, "/v1/studies", &study).await;
        assert_eq!(status, 201, "{second}");
        assert_eq!(
            (second["new_jobs"].as_i64(), second["cached_jobs"].as_i64()),
            (Some(0), Some(2))
        );
        let id2 = second["id"].as_i64().unwrap();
        let end2 = study_end(&url, id2, 30.0).await;
        assert_eq!(end2["state"], "done", "{end2}");
        let profile2 = get(&url, &format!("/v1/studies/{id2}/profile")).await;
        assert_eq!(profile2["curves"], profile["curves"]);
        assert_eq!(metric(&url, "hemoflux_results_total").await, 2.0);

        // An operator removes the collision's result: it is kept aside with its reason, the job is
        // queued again, both studies that used it run again, and once a worker has recomputed it
        // each is solved anew, to the same profile (the scene is deterministic).
        let cc = end2["sweeps"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["role"] == "cc")
            .unwrap()["sweep"]
            .as_i64()
            .unwrap();
        let rows = get(&url, &format!("/v1/sweeps/{cc}/results")).await;
        let job = rows["results"][0]["job_id"].as_str().unwrap().to_string();
        let remove = format!("/v1/results/{job}/remove");
        for (body, field) in [(json!({}), "reason"), (json!({"reason": "  "}), "reason")] {
            let (status, answer) = post(&url, &remove, &body).await;
            assert_eq!((status, answer["field"].as_str()), (422, Some(field)), "{answer}");
        }
        assert_eq!(metric(&url, "hemoflux_results_total").await, 2.0, "a refusal changed nothing");
        let (status, removed) = post(&url, &remove, &json!({"reason": "wrong wall spacing"})).await;
        assert_eq!(status, 200, "{removed}");
        assert_eq!(removed["state"], "queued");
        assert_eq!(removed["studies"], json!([id, id2]));
        let (status, again) = post(&url, &remove, &json!({"reason": "twice"})).await;
        assert_eq!(status, 404, "{again}");
        assert_eq!(metric(&url, "hemoflux_results_total").await, 1.0);
        for study in [id, id2] {
            let v = get(&url, &format!("/v1/studies/{study}")).await;
            assert_eq!(v["state"], "running", "{v}");
        }
        let _w3 = worker(&url, "w3", &["--max-idle", "30"]);
        for (study, solves) in [(id, 2), (id2, 2)] {
            let end = study_end(&url, study, 300.0).await;
            assert_eq!((end["state"].as_str(), end["solves"].as_i64()), (Some("done"), Some(solves)), "{end}");
            let p = get(&url, &format!("/v1/studies/{study}/profile")).await;
            assert_eq!(p["curves"], profile["curves"]);
        }
        let rows = get(&url, &format!("/v1/sweeps/{cc}/results")).await;
        assert_eq!(rows["results"][0]["state"], "done");
        assert_eq!(metric(&url, "hemoflux_results_total").await, 2.0, "recomputed once");
        let store = hemoflux_server::store::Store::open(&db).await.unwrap();
        assert_eq!(store.removed_results(&job).await.unwrap(), ["wrong wall spacing"]);
    });
}

/// Without a token given the coordinator makes its admin token at first start, beside the
/// database (`DB.token`, mode 0600, printed once), and asks for it on every write; a restart reads
/// the same token back; a token file others may read is refused; `--insecure-no-token` is for
/// loopback binds only, refused on any other before anything is created.
#[test]
fn the_coordinator_makes_an_admin_token_at_first_start_and_asks_for_it() {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("admin-token");
    let db = dir.join("db.sqlite");
    let start = || {
        let (mut child, url) = serve(&db, 0, &[], Stdio::piped());
        // The line about the token, and the rest drained so that the coordinator never blocks.
        let (tx, rx) = std::sync::mpsc::channel();
        let stderr = BufReader::new(child.stderr.take().unwrap());
        std::thread::spawn(move || {
            for line in stderr.lines().map_while(Result::ok) {
                if line.contains("admin token") {
                    let _ = tx.send(line);
                }
            }
        });
        let said = rx.recv_timeout(Duration::from_secs(10)).unwrap();
        (Proc(child), url, said)
    };
    let path = dir.join("db.sqlite.token");
    let (c, url, said) = start();
    let token = std::fs::read_to_string(&path).unwrap().trim().to_string();
    assert_eq!(token.len(), 64, "{token}");
    assert!(said.contains(&token), "the first start prints it: {said}");
    let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    let sweep = json!({"kind": "probe", "work": [1], "seed": [1]});
    rt().block_on(async {
        let (status, v) = post(&url, "/v1/sweeps", &sweep).await;
        assert_eq!(status, 401, "{v}");
        assert!(
            v["error"].as_str().is_some_and(|e| e.contains("token")),
            "{v}"
        );
        let client = reqwest::Client::new();
        let with = client
            .post(format!("{url}/v1/sweeps"))
            .bearer_auth(&token)
            .json(&sweep)
            .send()
            .await
            .unwrap();
        assert_eq!(with.status().as_u16(), 201);
    });
    drop(c);
    let (c, url, said) = start();
    assert!(
        !said.contains(&token) && said.contains("db.sqlite.token"),
        "{said}"
    );
    rt().block_on(async {
        let client = reqwest::Client::new();
        let again = client
            .post(format!("{url}/v1/sweeps"))
            .bearer_auth(&token)
            .json(&sweep)
            .send()
            .await
            .unwrap();
        assert_eq!(
            again.status().as_u16(),
            201,
            "the same token after a restart"
        );
    });
    drop(c);
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
    let serve = |db: &Path, bind: &str, extra: &[&str]| {
        let mut args = vec!["serve", "--db", db.to_str().unwrap(), "--bind", bind];
        args.extend(extra);
        Command::new(hemoflux_bin()).args(args).output().unwrap()
    };
    let o = serve(&db, "127.0.0.1:0", &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("db.sqlite.token") && err.contains("644"),
        "{err}"
    );
    let open = dir.join("open.sqlite");
    let o = serve(&open, "0.0.0.0:0", &["--insecure-no-token"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("insecure_no_token"), "{err}");
    assert!(!open.exists() && !dir.join("open.sqlite.token").exists());
}

/// `--lease-seconds` outside 0.1 s … one day is refused before the coordinator starts, naming the
/// field: 1e16 s overflowed the lease's expiry and 0.0001 s truncated to zero.
#[test]
fn lease_seconds_out_of_range_are_refused() {
    let dir = scratch("lease-range");
    for bad in ["1e16", "0.0001", "0", "-1", "NaN"] {
        let db = dir.join(format!("db-{bad}.sqlite"));
        let o = Command::new(hemoflux_bin())
            .args([
                "serve",
                "--bind",
                "127.0.0.1:0",
                &format!("--lease-seconds={bad}"),
                "--db",
            ])
            .arg(&db)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{bad}: {stderr}");
        assert!(
            stderr.contains("lease_seconds: must be between 0.1 and 86400 s"),
            "{bad}: {stderr}"
        );
        assert!(!db.exists(), "{bad}: created {}", db.display());
    }
}

/// A lease its worker ended itself cannot complete the job: after a non-retryable `fail` the job stays
/// failed, after a `release` it stays queued, and the same token's result is refused with 409 both
/// times (before, the job became done).
#[test]
fn a_lease_its_worker_ended_cannot_complete() {
    let dir = scratch("ended-lease");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let (_, created) = post(&url, "/v1/sweeps", &json!({"kind": "probe", "work": [1], "seed": [1, 2]})).await;
        let id = created["id"].as_i64().unwrap();
        let lease = || {
            let url = url.clone();
            async move {
                let (status, l) = post(&url, "/v1/worker/lease", &json!({"worker": "w", "host": "test"})).await;
                assert_eq!(status, 200, "{l}");
                l
            }
        };
        let complete = |l: &Value| {
            let body = json!({
                "job_id": l["job_id"], "lease_token": l["lease_token"], "output": {"by": "w"},
                "provenance": {"worker": "w", "host": "test", "started_ms": now_ms(), "ended_ms": now_ms(), "cpu_seconds": 0.0},
            });
            let url = url.clone();
            async move { post(&url, "/v1/worker/complete", &body).await }
        };
        let first = lease().await;
        let (s, body) = post(&url, "/v1/worker/fail", &json!({"job_id": first["job_id"], "lease_token": first["lease_token"], "message": "boom", "retryable": false})).await;
        assert_eq!(s, 200, "{body}");
        let (s, body) = complete(&first).await;
        assert_eq!(s, 409, "{body}");
        assert!(body.to_string().contains("ended by its worker"), "{body}");
        let second = lease().await;
        assert_ne!(second["job_id"], first["job_id"]);
        let (s, body) = post(&url, "/v1/worker/release", &json!({"job_id": second["job_id"], "lease_token": second["lease_token"]})).await;
        assert_eq!(s, 200, "{body}");
        let (s, body) = complete(&second).await;
        assert_eq!(s, 409, "{body}");
        let status = get(&url, &format!("/v1/sweeps/{id}")).await;
        assert_eq!(status["counts"]["done"], 0, "{status}");
        assert_eq!(status["counts"]["failed"], 1, "{status}");
        assert_eq!(status["counts"]["queued"], 1, "{status}");
        assert_eq!(metric(&url, "hemoflux_results_total").await, 0.0);
    });
}

/// Provenance is validated before anything is stored (names: letters, digits and `. _ : @ + - /`, at
/// most 200 characters; times ordered and within a day of the coordinator's clock; CPU seconds finite
/// and ≥ 0; failure messages at most 4000 characters), each refusal 422 naming the field with the
/// job still leased; and the results CSV quotes every text field and defuses a formula.
#[test]
fn provenance_is_bounded_and_the_results_csv_is_safe() {
    let dir = scratch("provenance");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let (_, created) = post(&url, "/v1/sweeps", &json!({"kind": "probe", "work": [1], "seed": [1, 2]})).await;
        let id = created["id"].as_i64().unwrap();
        let (s, v) = post(&url, "/v1/worker/lease", &json!({"worker": "w\n=HYPERLINK(\"http://evil.example\")", "host": "h"})).await;
        assert_eq!((s, v["field"].as_str()), (422, Some("worker")), "{v}");
        let (s, v) = post(&url, "/v1/worker/lease", &json!({"worker": "w".repeat(201), "host": "h"})).await;
        assert_eq!((s, v["field"].as_str()), (422, Some("worker")), "{v}");
        let (_, first) = post(&url, "/v1/worker/lease", &json!({"worker": "w1", "host": "h"})).await;
        let now = now_ms();
        let good = json!({"worker": "w1", "host": "h", "started_ms": now - 1000, "ended_ms": now, "cpu_seconds": 0.9});
        let with = |key: &str, value: Value| {
            let mut p = good.clone();
            p[key] = value;
            json!({"job_id": first["job_id"], "lease_token": first["lease_token"], "output": {"value": 1}, "provenance": p})
        };
        let cases = [
            ("started_ms", json!(-9_000_000_000_000_000_000i64), "provenance.started_ms"),
            ("ended_ms", json!(9_000_000_000_000_000_000i64), "provenance.ended_ms"),
            ("ended_ms", json!(now - 2000), "provenance.ended_ms"),
            ("cpu_seconds", json!(-1e308), "provenance.cpu_seconds"),
            ("worker", json!("x".repeat(600_000)), "body"),
            ("worker", json!("w1\r\n=cmd"), "provenance.worker"),
            ("host", json!("@evil"), "provenance.host"),
        ];
        for (key, value, field) in cases {
            let (s, v) = post(&url, "/v1/worker/complete", &with(key, value)).await;
            // A 600 KB name makes the body exceed its limit of 1 MiB only with the rest; either way
            // it is refused before anything is stored.
            assert!(s == 422 || (field == "body" && s == 413), "{key}: {s} {v}");
            if s == 422 && field != "body" {
                assert_eq!(v["field"].as_str(), Some(field), "{key}: {v}");
            }
        }
        let status = get(&url, &format!("/v1/sweeps/{id}")).await;
        assert_eq!((status["counts"]["leased"].as_i64(), status["counts"]["done"].as_i64()), (Some(1), Some(0)), "{status}");
        let (s, v) = post(&url, "/v1/worker/fail", &json!({"job_id": first["job_id"], "lease_token": first["lease_token"], "message": "m".repeat(900_000), "retryable": false})).await;
        assert_eq!((s, v["field"].as_str()), (422, Some("message")), "{v}");
        let (s, _) = post(&url, "/v1/worker/fail", &json!({"job_id": first["job_id"], "lease_token": first["lease_token"], "message": "=HYPERLINK(\"http://evil.example\",\"x\")", "retryable": false})).await;
        assert_eq!(s, 200);
        let (_, second) = post(&url, "/v1/worker/lease", &json!({"worker": "w2", "host": "h"})).await;
        let (s, v) = post(&url, "/v1/worker/complete", &json!({"job_id": second["job_id"], "lease_token": second["lease_token"], "output": {"value": 2}, "provenance": {"worker": "w2", "host": "h", "started_ms": now, "ended_ms": now_ms(), "cpu_seconds": 0.1}})).await;
        assert_eq!(s, 200, "{v}");
        let csv = reqwest::get(format!("{url}/v1/sweeps/{id}/results?format=csv")).await.unwrap().text().await.unwrap();
        assert_eq!(csv.lines().count(), 3, "{csv}");
        assert!(csv.contains(r#""'=HYPERLINK(""http://evil.example"",""x"")""#), "{csv}");
        assert!(csv.contains(r#","w2","#), "{csv}");
        assert!(!csv.lines().any(|l| l.split(',').any(|f| f.starts_with('='))), "{csv}");
        // Proper columns: a column per scalar of the specs and of the outputs, no JSON in a cell.
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
        let (seed, value) = (col("\"spec.seed\""), col("\"output.value\""));
        let done: Vec<&str> = csv.lines().find(|l| l.contains("\"w2\"")).unwrap().split(',').collect();
        assert_eq!(done.len(), header.len(), "{csv}");
        assert_eq!(done[value], "2", "{csv}");
        assert!(done[seed] == "1" || done[seed] == "2" || done[seed] == "1.0" || done[seed] == "2.0", "{csv}");
        assert!(!csv.contains('{'), "{csv}");
    });
}

/// `hemoflux` with `args`, which must exit with `code`: its stdout, or its stderr when it fails.
fn cli(args: &[&str], code: i32) -> String {
    let o = Command::new(hemoflux_bin()).args(args).output().unwrap();
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert_eq!(o.status.code(), Some(code), "{args:?}: {out} {err}");
    if code == 0 {
        out.into_owned()
    } else {
        err.into_owned()
    }
}

/// Results shipped as files (`hemoflux export`, `hemoflux import`): a fresh store takes them once (a
/// second import stores nothing new) and then answers the same sweep from them; a truncated file, a
/// result of another solver version and one whose spec is not its identity are refused naming the
/// file and line, with nothing of the other files stored.
#[test]
fn shipped_results_load_once_and_stale_or_broken_files_are_refused() {
    let dir = scratch("shipped");
    let (a, b) = (dir.join("a.sqlite"), dir.join("b.sqlite"));
    let ship = dir.join("ship");
    let (mut c, url) = coordinator(&a, 0, &[]);
    let sweep = json!({"kind": "probe", "work": [1], "seed": [1, 2, 3]});
    rt().block_on(async {
        let (_, first) = post(&url, "/v1/sweeps", &sweep).await;
        let _w = worker(&url, "w", &["--max-idle", "2"]);
        wait_for(&url, first["id"].as_i64().unwrap(), 30.0, |v| {
            v["complete"] == true
        })
        .await;
        let (_, more) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [1], "seed": [4]}),
        )
        .await;
        wait_for(&url, more["id"].as_i64().unwrap(), 30.0, |v| {
            v["complete"] == true
        })
        .await;
    });
    c.kill9();
    let all = dir.join("all.jsonl");
    assert!(cli(
        &[
            "export",
            "--db",
            a.to_str().unwrap(),
            "--out",
            all.to_str().unwrap()
        ],
        0
    )
    .contains("wrote 4 results"));
    let lines: Vec<String> = std::fs::read_to_string(&all)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    let seed = |l: &str| {
        serde_json::from_str::<Value>(l).unwrap()["spec"]["seed"]
            .as_f64()
            .unwrap()
    };
    let (four, three): (Vec<&String>, Vec<&String>) = lines.iter().partition(|l| seed(l) == 4.0);
    std::fs::create_dir_all(&ship).unwrap();
    std::fs::write(
        ship.join("probes.jsonl"),
        three.iter().map(|l| format!("{l}\n")).collect::<String>(),
    )
    .unwrap();
    let import = |d: &Path, code: i32| {
        cli(
            &["import", d.to_str().unwrap(), "--db", b.to_str().unwrap()],
            code,
        )
    };
    assert!(import(&ship, 0).contains("3 stored, 0 already"));
    assert!(import(&ship, 0).contains("0 stored, 3 already"));
    // A broken file beside a good one: refused, naming it, and the good one is not stored either.
    let good = four[0].clone();
    let broken: Vec<(&str, String)> = vec![
        ("truncated", good[..good.len() / 2].to_string()),
        (
            "stale",
            good.replace(
                r#""solver_version":"hemoflux-core "#,
                r#""solver_version":"hemoflux-core 0.0.9-"#,
            ) + "\n",
        ),
        (
            "tampered",
            good.replace(r#""seed":4.0"#, r#""seed":5.0"#) + "\n",
        ),
    ];
    for (name, text) in broken {
        let mixed = dir.join(format!("mixed-{name}"));
        std::fs::create_dir_all(&mixed).unwrap();
        std::fs::write(mixed.join("a-good.jsonl"), format!("{good}\n")).unwrap();
        std::fs::write(mixed.join("b-bad.jsonl"), &text).unwrap();
        let err = import(&mixed, 2);
        assert!(err.contains("b-bad.jsonl:"), "{name}: {err}");
        let why = match name {
            "truncated" => "truncated",
            "stale" => "stale",
            _ => "not the identity",
        };
        assert!(err.contains(why), "{name}: {err}");
    }
    let held = dir.join("held.jsonl");
    assert!(cli(
        &[
            "export",
            "--db",
            b.to_str().unwrap(),
            "--out",
            held.to_str().unwrap()
        ],
        0
    )
    .contains("wrote 3 results"));
    // The imported store answers the sweep from its results.
    let (_c2, url2) = coordinator(&b, 0, &[]);
    rt().block_on(async {
        let (status, again) = post(&url2, "/v1/sweeps", &sweep).await;
        assert_eq!(
            (status, again["cached_jobs"].as_i64()),
            (201, Some(3)),
            "{again}"
        );
        let v = get(&url2, &format!("/v1/sweeps/{}", again["id"])).await;
        assert_eq!(v["complete"], true, "{v}");
    });
}

/// An output is checked against its job's kind before it is stored: a collision result without the
/// numbers a table reads, or with a body outside the channel, is refused with 422 naming the field,
/// the job stays leased, and the table built from the store afterwards is served (before, one
/// `{"garbage": true}` made `GET /v1/tables/cc` answer 500 for everyone).
#[test]
fn outputs_are_checked_against_their_kind() {
    let dir = scratch("outputs");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let (_, created) = post(&url, "/v1/sweeps", &json!({"kind": "collision", "pair": "cc", "lz": 12, "ca": [1], "z0": [4], "dy": [0], "dz": [2], "fidelity": "draft"})).await;
        let id = created["id"].as_i64().unwrap();
        let (_, lease) = post(&url, "/v1/worker/lease", &json!({"worker": "w", "host": "h"})).await;
        let complete = |output: Value| {
            let body = json!({"job_id": lease["job_id"], "lease_token": lease["lease_token"], "output": output,
                "provenance": {"worker": "w", "host": "h", "started_ms": now_ms(), "ended_ms": now_ms(), "cpu_seconds": 1.0}});
            let url = url.clone();
            async move { post(&url, "/v1/worker/complete", &body).await }
        };
        let good = json!({"delta_near_center": 0.1, "delta_near_wall": -0.05, "z_final_near_center": 4.1, "z_final_near_wall": 1.95});
        let with = |key: &str, v: Value| {
            let mut o = good.clone();
            o[key] = v;
            o
        };
        for (output, field) in [
            (json!({"garbage": true}), "output.delta_near_center"),
            (json!([1, 2]), "output"),
            (with("delta_near_wall", json!("0.1")), "output.delta_near_wall"),
            (with("z_final_near_center", json!(99.0)), "output.z_final_near_center"),
            (with("z_final_near_wall", Value::Null), "output.z_final_near_wall"),
        ] {
            let (s, v) = complete(output.clone()).await;
            assert_eq!((s, v["field"].as_str()), (422, Some(field)), "{output}: {v}");
        }
        let status = get(&url, &format!("/v1/sweeps/{id}")).await;
        assert_eq!(status["counts"]["leased"], 1, "{status}");
        let (s, v) = complete(good).await;
        assert_eq!(s, 200, "{v}");
        let table = reqwest::get(format!("{url}/v1/tables/cc?lz=12&ca=1&fidelity=draft")).await.unwrap();
        assert_eq!(table.status().as_u16(), 200);
    });
}

/// A coordinator outage is not a worker crash: killed with a job leased and restarted after three
/// times the lease, the coordinator gives the open lease its duration again, the worker's heartbeats
/// keep it, its result is accepted, and no crash is counted (before: one crash per outage, and the
/// job queued again).
#[test]
fn a_coordinator_outage_counts_no_crash() {
    let dir = scratch("outage");
    let db = dir.join("db.sqlite");
    let port = free_port();
    let (mut c, url) = coordinator(&db, port, &["--lease-seconds", "1"]);
    rt().block_on(async {
        let (_, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [600], "seed": [1]}),
        )
        .await;
        let id = created["id"].as_i64().unwrap();
        let _w = worker(&url, "w", &["--max-idle", "30"]);
        wait_for(&url, id, 30.0, |v| v["counts"]["leased"] == 1).await;
        c.kill9();
        tokio::time::sleep(Duration::from_secs(3)).await;
        let (_c2, url2) = coordinator(&db, port, &["--lease-seconds", "1"]);
        assert_eq!(url, url2);
        let status = wait_for(&url, id, 90.0, |v| v["complete"] == true).await;
        assert_eq!(status["counts"]["done"], 1, "{status}");
        assert_eq!(metric(&url, "hemoflux_crashes_total").await, 0.0);
        assert_eq!(metric(&url, "hemoflux_results_total").await, 1.0);
    });
}

/// A worker with a spool loses no result to a coordinator outage it does not outlive: the job
/// finishes while the coordinator is down, the worker keeps the report on disk and is killed while
/// still offering it; after the restart another worker on the same spool sends that report before
/// leasing anything, so the job is done with the first worker's result, computed once, no crash
/// counted and the spool empty.
#[test]
fn a_kept_report_outlives_its_worker_and_the_coordinator_outage() {
    let dir = scratch("spool");
    let (db, spool) = (dir.join("db.sqlite"), dir.join("spool"));
    let spool_arg = spool.to_str().unwrap();
    let port = free_port();
    let (mut c, url) = coordinator(&db, port, &["--lease-seconds", "30"]);
    rt().block_on(async {
        let (_, created) = post(
            &url,
            "/v1/sweeps",
            &json!({"kind": "probe", "work": [300], "seed": [3]}),
        )
        .await;
        let id = created["id"].as_i64().unwrap();
        let mut first = worker(&url, "first", &["--spool-dir", spool_arg]);
        wait_for(&url, id, 30.0, |v| v["counts"]["leased"] == 1).await;
        c.kill9();
        // The reports the worker counts as kept: `.json` files, not the hidden temporary a report
        // is written to before it is renamed into place (a worker killed between the two leaves
        // only the temporary, which is no report).
        let kept = |spool: &Path| -> Vec<PathBuf> {
            std::fs::read_dir(spool)
                .map(|d| {
                    d.filter_map(|e| e.ok().map(|e| e.path()))
                        .filter(|p| {
                            let name = p.file_name().unwrap().to_string_lossy();
                            name.ends_with(".json") && !name.starts_with('.')
                        })
                        .collect()
                })
                .unwrap_or_default()
        };
        let deadline = Instant::now() + Duration::from_secs(60);
        while kept(&spool).is_empty() {
            assert!(Instant::now() < deadline, "no report kept in 60 s");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        first.kill9();
        let files = kept(&spool);
        assert_eq!(files.len(), 1, "{files:?}");
        let report: Value = serde_json::from_slice(&std::fs::read(&files[0]).unwrap()).unwrap();
        assert_eq!(report["path"], "/v1/worker/complete");
        assert_eq!(report["body"]["provenance"]["worker"], "first");
        let (_c2, url2) = coordinator(&db, port, &["--lease-seconds", "30"]);
        assert_eq!(url, url2);
        let _second = worker(
            &url,
            "second",
            &["--spool-dir", spool_arg, "--max-idle", "5"],
        );
        let status = wait_for(&url, id, 60.0, |v| v["complete"] == true).await;
        assert_eq!(status["counts"]["done"], 1, "{status}");
        let results = get(&url, &format!("/v1/sweeps/{id}/results")).await;
        let rows = results["results"].as_array().unwrap();
        assert_eq!(rows[0]["worker"], "first", "{rows:?}");
        assert_eq!(rows[0]["output"], run_locally(300.0, 3.0));
        assert_eq!(metric(&url, "hemoflux_results_total").await, 1.0);
        assert_eq!(metric(&url, "hemoflux_crashes_total").await, 0.0);
        let deadline = Instant::now() + Duration::from_secs(10);
        while !kept(&spool).is_empty() {
            assert!(
                Instant::now() < deadline,
                "the delivered report is still kept"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
}

/// Stops the coordinator by `signal` (`KILL` or `TERM`) and waits for it to exit.
fn stop_by(c: &mut Proc, signal: &str) {
    let pid = c.0.id().to_string();
    assert!(Command::new("kill")
        .args([&format!("-{signal}"), &pid])
        .status()
        .unwrap()
        .success());
    c.0.wait().unwrap();
}

/// Outages of the coordinator during a sweep with both workers' leases open, by kill -9 and by
/// SIGTERM, for 2 s under a 10 s lease and for 3 × a 3 s lease (leases long enough that a worker
/// starved by a loaded machine still heartbeats in time once the coordinator is back, so that only
/// the outage is tested): every job done with exactly one
/// result, no crash counted, and no job leased twice (computed twice) in any of the four: the
/// restarted coordinator gives the open leases their duration again and the workers, still
/// heartbeating, keep them.
#[test]
fn coordinator_outages_lose_nothing_count_no_crash_and_compute_nothing_twice() {
    for (signal, lease, outage) in [
        ("KILL", 10.0, 2.0),
        ("TERM", 10.0, 2.0),
        ("KILL", 3.0, 9.0),
        ("TERM", 3.0, 9.0),
    ] {
        let case = format!("{signal}, lease {lease} s, outage {outage} s");
        let dir = scratch(&format!("outage-{signal}-{lease}"));
        let db = dir.join("db.sqlite");
        let port = free_port();
        let lease_arg = lease.to_string();
        let flags = ["--lease-seconds", lease_arg.as_str()];
        let (mut c, url) = coordinator(&db, port, &flags);
        let jobs = 2;
        rt().block_on(async {
            let (_, created) = post(
                &url,
                "/v1/sweeps",
                &json!({"kind": "probe", "work": [100], "seed": {"from": 1, "to": jobs, "step": 1}}),
            )
            .await;
            let id = created["id"].as_i64().unwrap();
            let _workers = [
                worker(&url, "a", &["--max-idle", "20"]),
                worker(&url, "b", &["--max-idle", "20"]),
            ];
            wait_for(&url, id, 30.0, |v| v["counts"]["leased"] == 2).await;
            stop_by(&mut c, signal);
            tokio::time::sleep(Duration::from_secs_f64(outage)).await;
            let (_c2, url2) = coordinator(&db, port, &flags);
            assert_eq!(url, url2);
            let status = wait_for(&url, id, 120.0, |v| v["complete"] == true).await;
            assert_eq!(status["counts"]["done"], jobs, "{case}: {status}");
            assert_eq!(metric(&url, "hemoflux_results_total").await, f64::from(jobs), "{case}");
            assert_eq!(metric(&url, "hemoflux_crashes_total").await, 0.0, "{case}");
            let results = get(&url, &format!("/v1/sweeps/{id}/results")).await;
            let store = hemoflux_server::store::Store::open(&db).await.unwrap();
            for row in results["results"].as_array().unwrap() {
                let job = row["job_id"].as_str().unwrap();
                let attempts = store.attempts(job).await.unwrap();
                assert_eq!(attempts.len(), 1, "{case}: job {job} leased {attempts:?}");
                let seed = row["spec"]["seed"].as_f64().unwrap();
                assert_eq!(row["output"], run_locally(100.0, seed), "{case}");
            }
        });
    }
}

/// SIGTERM stops the coordinator gracefully: a large submission in flight when the signal comes is
/// finished and answered, the process exits 0, and the sweep is there after a restart.
#[test]
fn sigterm_lets_the_coordinator_finish_its_requests() {
    let dir = scratch("sigterm-coordinator");
    let db = dir.join("db.sqlite");
    let (mut c, url) = coordinator(&db, 0, &[]);
    rt().block_on(async {
        let big =
            json!({"kind": "probe", "work": [1], "seed": {"from": 1, "to": 20000, "step": 1}});
        let request = tokio::spawn({
            let url = url.clone();
            async move { post(&url, "/v1/sweeps", &big).await }
        });
        tokio::time::sleep(Duration::from_millis(300)).await;
        let pid = c.0.id().to_string();
        assert!(Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success());
        let (status, created) = request.await.unwrap();
        assert_eq!(
            (status, created["jobs"].as_i64()),
            (201, Some(20000)),
            "{created}"
        );
        let exit = c.0.wait().unwrap();
        assert!(exit.success(), "coordinator exited with {exit}");
        let (_c2, url2) = coordinator(&db, 0, &[]);
        let v = get(&url2, "/v1/sweeps/1").await;
        assert_eq!(v["total"], 20000, "{v}");
    });
}

/// Reads from `s` until the peer closes or `secs` pass: what arrived, and whether it closed.
fn read_until_closed(s: &mut std::net::TcpStream, secs: f64) -> (String, bool) {
    use std::io::Read;
    s.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs_f64(secs);
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    while Instant::now() < deadline {
        match s.read(&mut buf) {
            Ok(0) => return (String::from_utf8_lossy(&got).into_owned(), true),
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return (String::from_utf8_lossy(&got).into_owned(), true),
        }
    }
    (String::from_utf8_lossy(&got).into_owned(), false)
}

/// Slow and idle clients are bounded: a body that stops arriving is answered 408 (JSON naming the
/// body) after the body timeout, half-sent headers and an idle connection are closed after the
/// header timeout, connections beyond the limit are closed at once, and the coordinator answers
/// normally throughout; bad timeouts are refused at start naming the flag.
#[test]
fn slow_and_idle_clients_are_timed_out_and_connections_limited() {
    use std::io::Write;
    let dir = scratch("limits");
    for (flag, value) in [
        ("--header-timeout", "0"),
        ("--body-timeout", "1e9"),
        ("--max-connections", "0"),
        ("--read-rate-mb", "0"),
        ("--read-rate-mb", "nan"),
    ] {
        let o = Command::new(hemoflux_bin())
            .args([
                "serve",
                "--db",
                dir.join("never.sqlite").to_str().unwrap(),
                "--bind",
                "127.0.0.1:0",
                flag,
                value,
            ])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{flag}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(&flag[2..].replace('-', "_")), "{flag}: {err}");
    }
    let (_c, url) = coordinator(
        &dir.join("db.sqlite"),
        0,
        &[
            "--header-timeout",
            "1",
            "--body-timeout",
            "1",
            "--max-connections",
            "4",
        ],
    );
    let addr = url.trim_start_matches("http://").to_string();
    let connect = || std::net::TcpStream::connect(&addr).unwrap();
    // A body announced as 100 bytes of which 8 arrive.
    let mut slow = connect();
    write!(slow, "POST /v1/sweeps HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{{\"kind\":").unwrap();
    let t0 = Instant::now();
    let (answer, _) = read_until_closed(&mut slow, 5.0);
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(answer.contains(r#""field":"body""#), "{answer}");
    assert!(t0.elapsed() < Duration::from_secs(4));
    drop(slow);
    // Half-sent headers, and a connection that sends nothing: closed after about a second.
    let mut loris = connect();
    write!(
        loris,
        "POST /v1/sweeps HTTP/1.1\r\nHost: {addr}\r\nX-Slow: "
    )
    .unwrap();
    let mut idle = connect();
    let t0 = Instant::now();
    assert!(
        read_until_closed(&mut loris, 5.0).1,
        "half-sent headers still open"
    );
    assert!(
        read_until_closed(&mut idle, 5.0).1,
        "idle connection still open"
    );
    assert!(t0.elapsed() < Duration::from_secs(4));
    drop((loris, idle));
    std::thread::sleep(Duration::from_millis(200));
    // Four idle connections fill the limit; a fifth is closed at once, without an answer.
    let held: Vec<_> = (0..4).map(|_| connect()).collect();
    std::thread::sleep(Duration::from_millis(200));
    let mut fifth = connect();
    let t0 = Instant::now();
    let (answer, closed) = read_until_closed(&mut fifth, 0.9);
    assert!(
        closed && answer.is_empty() && t0.elapsed() < Duration::from_millis(900),
        "{answer:?}"
    );
    drop(held);
    // Once they are gone (closed by their header timeout at the latest), requests are answered.
    std::thread::sleep(Duration::from_millis(1500));
    rt().block_on(async {
        let r = reqwest::get(format!("{url}/healthz")).await.unwrap();
        assert_eq!(r.status().as_u16(), 200);
    });
}

/// Reads without the admin token share the read budget: at 0.1 MB/s (a bucket of 100 kB) twelve
/// reads of the 26 kB API description are held until the budget covers them (about 2 s beyond the
/// first 100 kB), while the same reads with the token are answered at once; every answer is whole.
#[test]
fn reads_without_the_token_share_the_read_budget() {
    let dir = scratch("read-budget");
    let (_c, url) = coordinator(
        &dir.join("db.sqlite"),
        0,
        &["--token", "budget-secret", "--read-rate-mb", "0.1"],
    );
    let reads = |token: Option<&str>| {
        rt().block_on(async {
            let http = reqwest::Client::new();
            let t0 = Instant::now();
            let mut bytes = 0;
            for _ in 0..12 {
                let mut r = http.get(format!("{url}/v1/openapi.json"));
                if let Some(t) = token {
                    r = r.bearer_auth(t);
                }
                let r = r.send().await.unwrap();
                assert_eq!(r.status().as_u16(), 200);
                let body = r.bytes().await.unwrap();
                serde_json::from_slice::<Value>(&body).unwrap();
                bytes += body.len();
            }
            (t0.elapsed().as_secs_f64(), bytes)
        })
    };
    let (fast, bytes) = reads(Some("budget-secret"));
    let (held, _) = reads(None);
    let least = (bytes as f64 - 1e5) / 1e5;
    eprintln!(
        "{bytes} bytes: {fast:.2} s with the token, {held:.2} s without (at least {least:.2})"
    );
    assert!(fast < 1.0, "with the token: {fast} s");
    assert!(
        held > 0.9 * least,
        "without the token: {held} s for {bytes} bytes"
    );
}

/// Reads have connections of their own beside the one writer, so a large submission being written
/// holds none of them (hardening item 8: with one connection a 20 000-job POST held `/metrics` for
/// 2–4 s). A first 20 000-job submission measures how long one takes; during a second, reads
/// issued from a tenth of that time on (the write under way; the second can take half as long as
/// the first, which a third left too little of) are answered before it returns, and show the
/// state from before it (WAL: the readers see the last commit).
#[test]
fn reads_are_answered_while_a_large_submission_is_written() {
    let dir = scratch("reads-beside-writes");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    let sweep = |from: u64| json!({"kind": "probe", "work": [1e-6], "seed": {"from": from, "to": from + 19_999, "step": 1}});
    rt().block_on(async {
        let t0 = Instant::now();
        let (status, _) = post(&url, "/v1/sweeps", &sweep(0)).await;
        assert_eq!(status, 201);
        let took = t0.elapsed();
        let queued = metric(&url, "hemoflux_jobs{state=\"queued\"}").await;
        assert_eq!(queued, 20_000.0);
        let second = {
            let url = url.clone();
            let body = sweep(20_000);
            tokio::spawn(async move {
                let (status, _) = post(&url, "/v1/sweeps", &body).await;
                (status, Instant::now())
            })
        };
        let t1 = Instant::now();
        tokio::time::sleep(took / 10).await;
        let mut answered = Vec::new();
        while !second.is_finished() {
            let asked = Instant::now();
            let queued = metric(&url, "hemoflux_jobs{state=\"queued\"}").await;
            let status = get(&url, "/v1/sweeps/1").await;
            answered.push((asked - t1, Instant::now(), queued, status["total"].clone()));
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let (status, returned) = second.await.unwrap();
        assert_eq!(status, 201);
        eprintln!(
            "first submission {took:?}; second {:?}; {} reads during it",
            returned - t1,
            answered.len()
        );
        let during: Vec<_> = answered
            .iter()
            .filter(|(_, done, _, _)| *done < returned)
            .collect();
        assert!(
            during.len() >= 2,
            "reads answered during the submission: {answered:?}"
        );
        for (asked, _, queued, total) in during {
            assert!(
                *queued == 20_000.0 || *queued == 40_000.0,
                "{asked:?}: {queued}"
            );
            assert_eq!(total, &json!(20_000));
        }
    });
}

/// A sweep's results page by page: pages of 10 of a 25-job sweep have `next` 10, 20 and null, hold
/// the whole answer's results in order, and a CSV page has its header and ten rows; a bad offset or
/// limit is refused with 422 naming it.
#[test]
fn results_come_whole_or_a_page_at_a_time() {
    let dir = scratch("results-pages");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), 0, &[]);
    rt().block_on(async {
        let sweep =
            json!({"kind": "probe", "work": [1e-6], "seed": {"from": 0, "to": 24, "step": 1}});
        let (status, created) = post(&url, "/v1/sweeps", &sweep).await;
        assert_eq!(status, 201, "{created}");
        let whole = get(&url, "/v1/sweeps/1/results").await;
        assert_eq!(whole["results"].as_array().unwrap().len(), 25);
        assert_eq!(whole["next"], Value::Null);
        let mut paged = Vec::new();
        let mut offset = json!(0);
        for want_next in [json!(10), json!(20), Value::Null] {
            let page = get(
                &url,
                &format!("/v1/sweeps/1/results?offset={offset}&limit=10"),
            )
            .await;
            assert_eq!(page["offset"], offset);
            assert_eq!(page["next"], want_next, "{page}");
            paged.extend(page["results"].as_array().unwrap().iter().cloned());
            offset = want_next;
        }
        assert_eq!(Value::Array(paged), whole["results"]);
        let csv = reqwest::get(format!(
            "{url}/v1/sweeps/1/results?format=csv&offset=5&limit=10"
        ))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
        assert_eq!(csv.lines().count(), 11, "{csv}");
        assert!(csv
            .lines()
            .nth(1)
            .unwrap()
            .contains(whole["results"][5]["job_id"].as_str().unwrap()));
        for (query, field) in [
            ("offset=-1", "offset"),
            ("offset=x", "offset"),
            ("limit=0", "limit"),
            ("limit=20001", "limit"),
            ("limit=1.5", "limit"),
        ] {
            let r = reqwest::get(format!("{url}/v1/sweeps/1/results?{query}"))
                .await
                .unwrap();
            assert_eq!(r.status().as_u16(), 422, "{query}");
            let v: Value = r.json().await.unwrap();
            assert_eq!(v["field"], field, "{query}: {v}");
        }
    });
}

/// A study with error bars on the shipped settled grid (data/results/lz12-ca1-draft-settled.jsonl,
/// imported): answered from the store with no worker, its summaries carry each hematocrit's
/// intervals (the draws counted, solved and failed adding up), its CSV the band's
/// columns and its SVG the band.
#[test]
fn a_study_with_error_bars_is_answered_from_shipped_results() {
    let dir = scratch("study-error-bars");
    let db = dir.join("s.sqlite");
    let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/results");
    let ship = dir.join("ship");
    std::fs::create_dir_all(&ship).unwrap();
    std::fs::copy(
        results.join("lz12-ca1-draft-settled.jsonl"),
        ship.join("settled.jsonl"),
    )
    .unwrap();
    cli(
        &[
            "import",
            ship.to_str().unwrap(),
            "--db",
            db.to_str().unwrap(),
        ],
        0,
    );
    let (_c, url) = coordinator(&db, 0, &[]);
    let study = json!({
        "lz": 12, "ca": 1, "fidelity": "draft", "ht": [0.1, 0.2], "d_bar": 0.014,
        "grid": {"settle_time": 110, "z0": [2, 3, 4, 5, 5.5]},
        "uncertainty": {"draws": 12, "seed": 7},
    });
    rt().block_on(async {
        let (status, created) = post(&url, "/v1/studies", &study).await;
        assert_eq!(status, 201, "{created}");
        assert_eq!(created["new_jobs"], 0, "{created}");
        let id = created["id"].as_i64().unwrap();
        let end = study_end(&url, id, 120.0).await;
        assert_eq!(end["state"], "done", "{end}");
        let profile = get(&url, &format!("/v1/studies/{id}/profile")).await;
        for s in profile["summaries"].as_array().unwrap() {
            let u = &s["uncertainty"];
            let failed: u64 = u["failed"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| f["count"].as_u64().unwrap())
                .sum();
            assert_eq!(u["draws"], 12, "{u}");
            assert_eq!(u["solved"].as_u64().unwrap() + failed, 12, "{u}");
            let l = &u["quantities"]["cfl_thickness_a"];
            assert!(
                l["low"].as_f64().unwrap() <= l["high"].as_f64().unwrap(),
                "{l}"
            );
        }
        let csv = reqwest::get(format!("{url}/v1/studies/{id}/profile?format=csv"))
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        assert!(
            csv.starts_with("ht,z_a,z_um,phi_c,phi_c_low,phi_c_median,phi_c_high\n"),
            "{}",
            &csv[..80]
        );
        let svg = reqwest::get(format!("{url}/v1/studies/{id}/profile?format=svg"))
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        assert!(svg.contains("<polygon"));
        // The sensitivities: ξ, α and every entry of the 11 × 3 × 6 table of each body, with the
        // shares of the stated uncertainties summing to one with the lift law's; kept once computed.
        let sens = get(&url, &format!("/v1/studies/{id}/sensitivity")).await;
        let all = sens["sensitivities"].as_array().unwrap();
        assert_eq!(all.len(), 2, "{sens}");
        for s in all {
            let params = s["parameters"].as_array().unwrap();
            assert_eq!(params.len(), 2 + 2 * 11 * 3 * 6);
            assert_eq!(params[0]["parameter"], "lift.xi");
            let shares: f64 = params[2..]
                .iter()
                .map(|p| p["share"][0].as_f64().unwrap())
                .sum::<f64>()
                + s["lift_share"][0].as_f64().unwrap();
            assert!((shares - 1.0).abs() < 1e-9, "{shares}");
        }
        let again = get(&url, &format!("/v1/studies/{id}/sensitivity")).await;
        assert_eq!(again, sens);
        // A design query on the study's input: the Ht of an 8.3 µm layer, and refusals naming
        // the field (a layer the range does not reach, no such quantity, too many draws).
        let (status, d) = post(
            &url,
            "/v1/design",
            &json!({"study": id, "quantity": "cfl_thickness_um", "target": 8.3}),
        )
        .await;
        assert_eq!(status, 200, "{d}");
        let ht = d["design"]["root"]["ht"].as_f64().unwrap();
        assert!(0.05 < ht && ht < 0.45, "{d}");
        for (body, field) in [
            (
                json!({"study": id, "quantity": "cfl_thickness_um", "target": 3}),
                "target",
            ),
            (
                json!({"study": id, "quantity": "thickness", "target": 8}),
                "quantity",
            ),
            (
                json!({"study": id, "quantity": "cfl_thickness_um", "target": 8.3,
                       "uncertainty": {"draws": 0}}),
                "uncertainty.draws",
            ),
            (
                json!({"study": id, "quantity": "cfl_thickness_um"}),
                "target",
            ),
        ] {
            let (status, v) = post(&url, "/v1/design", &body).await;
            assert_eq!((status, v["field"].as_str()), (422, Some(field)), "{v}");
        }
    });
}
