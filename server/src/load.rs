//! A load driver for the worker protocol: `connections` concurrent clients, each with its own HTTP
//! connection, lease and complete jobs as fast as the coordinator answers. Used by the load test and by
//! `hemoflux bench protocol`.

use std::time::{Duration, Instant};

use serde_json::json;

use hemoflux_jobs::protocol::Lease;

/// What a load run measured.
#[derive(Debug, Clone)]
pub struct LoadReport {
    /// Lease + complete cycles completed.
    pub cycles: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Latency of one cycle (lease request to completion answer), sorted, seconds.
    pub latencies: Vec<f64>,
    /// Job ids completed, in completion order.
    pub job_ids: Vec<String>,
}

impl LoadReport {
    /// Cycles per second.
    pub fn throughput(&self) -> f64 {
        self.cycles as f64 / self.seconds
    }

    /// The `q`-quantile of the cycle latency, seconds.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.latencies.is_empty() {
            return 0.0;
        }
        let k = ((self.latencies.len() - 1) as f64 * q).round() as usize;
        self.latencies[k]
    }
}

/// Drives the worker protocol at `url` until the queue is empty.
pub async fn drive(
    url: &str,
    token: Option<&str>,
    connections: usize,
) -> anyhow::Result<LoadReport> {
    let start = Instant::now();
    let mut tasks = Vec::new();
    for c in 0..connections {
        let url = url.to_string();
        let token = token.map(str::to_string);
        tasks.push(tokio::spawn(async move {
            let http = reqwest::Client::builder().pool_max_idle_per_host(1).build()?;
            let post = |path: &str, body: serde_json::Value| {
                let mut r = http.post(format!("{url}{path}")).json(&body);
                if let Some(t) = &token {
                    r = r.bearer_auth(t);
                }
                r.send()
            };
            let worker = format!("load-{c}");
            let mut lat = Vec::new();
            let mut ids = Vec::new();
            loop {
                let t0 = Instant::now();
                let r = post("/v1/worker/lease", json!({ "worker": worker, "host": "loopback" })).await?;
                if r.status() == reqwest::StatusCode::NO_CONTENT {
                    break;
                }
                let lease: Lease = r.error_for_status()?.json().await?;
                let now = hemoflux_jobs::protocol::now_ms();
                let r = post(
                    "/v1/worker/complete",
                    json!({
                        "job_id": lease.job_id,
                        "lease_token": lease.lease_token,
                        "output": { "load": true },
                        "provenance": { "worker": worker, "host": "loopback", "started_ms": now, "ended_ms": now, "cpu_seconds": 0.0 },
                    }),
                )
                .await?;
                r.error_for_status()?;
                lat.push(t0.elapsed().as_secs_f64());
                ids.push(lease.job_id);
            }
            anyhow::Ok((lat, ids))
        }));
    }
    let mut latencies = Vec::new();
    let mut job_ids = Vec::new();
    for t in tasks {
        let (lat, ids) = t.await??;
        latencies.extend(lat);
        job_ids.extend(ids);
    }
    let seconds = start
        .elapsed()
        .as_secs_f64()
        .max(Duration::from_micros(1).as_secs_f64());
    latencies.sort_by(f64::total_cmp);
    Ok(LoadReport {
        cycles: job_ids.len(),
        seconds,
        latencies,
        job_ids,
    })
}
