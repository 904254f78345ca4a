//! The worker protocol's shared vocabulary: a lease as the coordinator hands it out, the provenance
//! a worker reports with a result, and the limits both sides check names and messages against.

use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::field::FieldError;
use crate::spec::JobSpec;

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// A leased job, as handed to a worker.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Lease {
    /// Job id.
    pub job_id: String,
    /// The job.
    pub spec: JobSpec,
    /// Fences heartbeats and the result.
    pub lease_token: String,
    /// Attempt number, 1-based.
    pub attempt: i64,
    /// The lease lasts this long without a heartbeat.
    pub lease_ms: i64,
}

/// Provenance a worker reports with a result.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// Worker name.
    pub worker: String,
    /// Host name.
    pub host: String,
    /// Start, ms since the epoch.
    pub started_ms: i64,
    /// End, ms since the epoch.
    pub ended_ms: i64,
    /// CPU seconds used.
    pub cpu_seconds: f64,
}

/// The longest worker or host name, in characters.
pub const NAME_LIMIT: usize = 200;

/// The longest failure message stored, in characters (a worker cuts its own to this).
pub const MESSAGE_LIMIT: usize = 4000;

/// How far a result's times may lie from the coordinator's clock, ms: a day.
pub const CLOCK_SLACK_MS: i64 = 86_400_000;

/// Whether a worker or host name may hold `c`: an ASCII letter, a digit or one of `. _ : @ + - /`.
pub fn is_name_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || "._:@+-/".contains(c)
}

/// A worker or host name: 1 to [`NAME_LIMIT`] characters for which [`is_name_char`] holds, starting
/// with a letter or digit (so that no spreadsheet reads it as a formula).
///
/// # Errors
/// The field, and what is wrong.
pub fn check_name(field: &str, v: &str) -> Result<(), FieldError> {
    let n = v.chars().count();
    if n == 0 || n > NAME_LIMIT {
        return Err(FieldError::new(
            field,
            format!("must be 1 to {NAME_LIMIT} characters, got {n}"),
        ));
    }
    if let Some(c) = v.chars().find(|&c| !is_name_char(c)) {
        return Err(FieldError::new(
            field,
            format!("{c:?} is not allowed: letters, digits and . _ : @ + - / only"),
        ));
    }
    if !v.starts_with(|c: char| c.is_ascii_alphanumeric()) {
        return Err(FieldError::new(
            field,
            "must start with a letter or a digit",
        ));
    }
    Ok(())
}

/// A result's provenance: valid names, times ordered (and, given the coordinator's clock `now`, within
/// [`CLOCK_SLACK_MS`] of it), CPU seconds finite and non-negative.
///
/// # Errors
/// The first field that is wrong.
pub fn check_provenance(p: &Provenance, now: Option<i64>) -> Result<(), FieldError> {
    check_name("provenance.worker", &p.worker)?;
    check_name("provenance.host", &p.host)?;
    for (field, t) in [
        ("provenance.started_ms", p.started_ms),
        ("provenance.ended_ms", p.ended_ms),
    ] {
        if let Some(now) = now.filter(|now| (t - now).abs() > CLOCK_SLACK_MS) {
            return Err(FieldError::new(
                field,
                format!("{t} is more than a day from the coordinator's clock ({now})"),
            ));
        }
    }
    if p.ended_ms < p.started_ms {
        return Err(FieldError::new(
            "provenance.ended_ms",
            format!("{} is before started_ms {}", p.ended_ms, p.started_ms),
        ));
    }
    if !(p.cpu_seconds.is_finite() && p.cpu_seconds >= 0.0) {
        return Err(FieldError::new(
            "provenance.cpu_seconds",
            format!("must be a finite number ≥ 0, got {}", p.cpu_seconds),
        ));
    }
    Ok(())
}
