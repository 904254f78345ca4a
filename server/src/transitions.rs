//! Job states and the decisions that move a job between them, as plain functions (the store applies
//! them inside its transactions).
//!
//! queued → leased (a worker's lease) → done (its result) | queued (lease expired, a crash, or a
//! retryable failure, while attempts remain) | failed (attempts exhausted, or a fatal failure);
//! queued → cancelled (its sweeps cancelled); failed | cancelled → queued (retry).

use std::str::FromStr;

/// Where a job is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobState {
    /// Waiting for a worker.
    Queued,
    /// A worker holds a lease on it.
    Leased,
    /// Its result is in.
    Done,
    /// Failed for good.
    Failed,
    /// Cancelled before it ran.
    Cancelled,
}

impl FromStr for JobState {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<Self> {
        Ok(match s {
            "queued" => JobState::Queued,
            "leased" => JobState::Leased,
            "done" => JobState::Done,
            "failed" => JobState::Failed,
            "cancelled" => JobState::Cancelled,
            other => anyhow::bail!("unknown job state {other}"),
        })
    }
}

/// What to do with a reported result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompleteDecision {
    /// Store it; `late` when it comes from a lease that is no longer current.
    Accept {
        /// From an expired or superseded lease.
        late: bool,
    },
    /// The job has its result already: keep that one.
    AlreadyDone,
    /// The token was never issued for this job.
    Reject,
    /// The worker ended this lease itself (a reported failure or a release): it has given the job up
    /// and may not complete it.
    Ended,
}

/// A result is accepted once, fenced by its lease token: from the current lease always; from an expired
/// or superseded lease (a worker that was presumed dead) only while the point is not done yet; never
/// from a lease its worker ended itself by reporting a failure or releasing the job.
pub fn on_complete(
    state: JobState,
    token_issued_for_job: bool,
    token_is_current: bool,
    ended_by_worker: bool,
) -> CompleteDecision {
    if !token_issued_for_job {
        return CompleteDecision::Reject;
    }
    if ended_by_worker {
        return CompleteDecision::Ended;
    }
    match state {
        JobState::Done => CompleteDecision::AlreadyDone,
        JobState::Leased if token_is_current => CompleteDecision::Accept { late: false },
        JobState::Queued | JobState::Leased | JobState::Failed | JobState::Cancelled => {
            CompleteDecision::Accept { late: true }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_are_fenced_by_their_token() {
        use CompleteDecision::*;
        assert_eq!(
            on_complete(JobState::Leased, true, true, false),
            Accept { late: false }
        );
        assert_eq!(
            on_complete(JobState::Leased, true, false, false),
            Accept { late: true }
        );
        assert_eq!(
            on_complete(JobState::Queued, true, false, false),
            Accept { late: true }
        );
        assert_eq!(on_complete(JobState::Done, true, true, false), AlreadyDone);
        assert_eq!(on_complete(JobState::Done, true, false, false), AlreadyDone);
        assert_eq!(on_complete(JobState::Leased, false, false, false), Reject);
        // A lease its worker failed or released cannot complete, whatever became of the job.
        for state in [
            JobState::Queued,
            JobState::Leased,
            JobState::Failed,
            JobState::Cancelled,
        ] {
            assert_eq!(on_complete(state, true, false, true), Ended, "{state:?}");
        }
    }
}
