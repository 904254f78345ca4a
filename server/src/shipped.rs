//! Job results as files: `hemoflux export` writes a store's results as JSON Lines, `hemoflux import`
//! loads such files into a store, so that results computed once (the grids under `data/`) answer a
//! study on any machine at once.
//!
//! One result per line (docs/data.md): `{"job_id", "spec", "solver_version", "fidelity", "output",
//! "provenance": {"worker", "host", "started_ms", "ended_ms", "cpu_seconds"}}`. A line is accepted
//! only when its spec reads as a job, the job's identity computed here is `job_id`, its solver
//! version is this build's, and its provenance is well formed; the first line that is not names its
//! file and line, and nothing of any file is stored.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use hemoflux_jobs::protocol::Provenance;
use hemoflux_jobs::spec::{JobSpec, SOLVER_VERSION};

/// One shipped result.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShippedResult {
    /// The job's identity (hex SHA-256 of its canonical spec and the solver version).
    pub job_id: String,
    /// The job's canonical spec.
    pub spec: Value,
    /// The solver version that computed it.
    pub solver_version: String,
    /// The fidelity tier (none for probes).
    pub fidelity: Option<String>,
    /// The job's output.
    pub output: Value,
    /// Who computed it, when, and how long it took.
    pub provenance: Provenance,
}

/// Why a shipped file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}: {reason}", file.display())]
pub struct ShippedError {
    /// The file.
    pub file: PathBuf,
    /// Its line, 1-based (0: the file as a whole).
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

impl ShippedResult {
    /// Checks one result: its spec is a job whose identity is `job_id`, computed by this solver
    /// version, with well-formed provenance and an object as output.
    ///
    /// # Errors
    /// What is wrong, as text.
    pub fn verify(&self) -> Result<(), String> {
        if self.solver_version != SOLVER_VERSION {
            return Err(format!(
                "solver version {:?}, this build is {SOLVER_VERSION:?}: a stale result",
                self.solver_version
            ));
        }
        let spec: JobSpec = serde_json::from_value(self.spec.clone())
            .map_err(|e| format!("spec: not a job: {e}"))?;
        let id = spec.id();
        if id != self.job_id {
            return Err(format!(
                "job_id {} is not the identity of its spec ({id})",
                self.job_id
            ));
        }
        let fidelity = self
            .spec
            .get("fidelity")
            .and_then(Value::as_str)
            .map(str::to_string);
        if fidelity != self.fidelity {
            return Err(format!(
                "fidelity {:?} is not the spec's {fidelity:?}",
                self.fidelity
            ));
        }
        if !self.output.is_object() {
            return Err("output: not a JSON object".into());
        }
        // A shipped result may be older than a day: the clock is not checked.
        hemoflux_jobs::protocol::check_provenance(&self.provenance, None).map_err(|e| e.to_string())
    }
}

/// Every `*.jsonl` file under `dir` (recursively, in path order), each line verified.
///
/// # Errors
/// The first file or line that does not read or verify.
pub fn read_dir(dir: &Path) -> Result<Vec<(PathBuf, Vec<ShippedResult>)>, ShippedError> {
    let whole = |file: &Path, reason: String| ShippedError {
        file: file.to_path_buf(),
        line: 0,
        reason,
    };
    let mut files = Vec::new();
    collect(dir, &mut files).map_err(|e| whole(dir, e.to_string()))?;
    if files.is_empty() {
        return Err(whole(dir, "no *.jsonl file".into()));
    }
    files.sort();
    let mut all = Vec::with_capacity(files.len());
    for file in files {
        let text = std::fs::read_to_string(&file).map_err(|e| whole(&file, e.to_string()))?;
        if !text.is_empty() && !text.ends_with('\n') {
            return Err(whole(
                &file,
                "does not end with a newline: truncated".into(),
            ));
        }
        let mut records = Vec::new();
        for (k, line) in text.lines().enumerate() {
            let at = |reason: String| ShippedError {
                file: file.clone(),
                line: k + 1,
                reason,
            };
            let record: ShippedResult =
                serde_json::from_str(line).map_err(|e| at(e.to_string()))?;
            record.verify().map_err(at)?;
            records.push(record);
        }
        all.push((file, records));
    }
    Ok(all)
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            collect(&path, out)?;
        } else if path.extension().is_some_and(|e| e == "jsonl") {
            out.push(path);
        }
    }
    Ok(())
}

/// The results as JSON Lines, one per line, in the order given.
pub fn to_lines(results: &[ShippedResult]) -> String {
    let mut out = String::new();
    for r in results {
        out.push_str(&serde_json::to_string(r).expect("results serialize"));
        out.push('\n');
    }
    out
}
