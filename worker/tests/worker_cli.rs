//! The worker's command line: bad options are refused before anything is contacted or written.

use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("worker_cli")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs the worker against a coordinator address nothing listens on, with a spool and a cache
/// directory that do not exist yet; returns its exit code and stderr.
fn refused(name: &str, extra: &[&str]) -> (Option<i32>, String, PathBuf) {
    let dir = scratch(name);
    let out = Command::new(env!("CARGO_BIN_EXE_hemoflux-worker"))
        .args(["--server", "http://127.0.0.1:9", "--max-idle", "0.1"])
        .arg("--spool-dir")
        .arg(dir.join("spool"))
        .arg("--cache-dir")
        .arg(dir.join("cache"))
        .args(extra)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        dir,
    )
}

#[test]
fn zero_threads_are_refused_naming_the_option_and_nothing_is_written() {
    let (code, stderr, dir) = refused("threads", &["--threads", "0"]);
    assert_ne!(code, Some(0), "{stderr}");
    assert!(stderr.contains("threads: must be ≥ 1"), "{stderr}");
    assert!(!dir.join("spool").exists() && !dir.join("cache").exists());
}

#[test]
fn a_name_a_provenance_cannot_hold_is_refused_naming_the_option_and_nothing_is_written() {
    let (code, stderr, dir) = refused("name", &["--name", "=SUM(A1)"]);
    assert_ne!(code, Some(0), "{stderr}");
    assert!(stderr.contains("--name"), "{stderr}");
    assert!(stderr.contains("'='"), "{stderr}");
    assert!(!dir.join("spool").exists() && !dir.join("cache").exists());
}

#[test]
fn an_unknown_option_is_refused_by_the_parser() {
    let (code, stderr, _) = refused("unknown", &["--thread", "2"]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("--thread"), "{stderr}");
}
