//! Workers started by a real Slurm: a one-node cluster on localhost (munged, slurmctld and slurmd
//! with their own configuration, ports, socket and state under a scratch directory, started by the
//! test), docs/cluster.md's array script submitted with `sbatch` as it is written there, and a
//! sweep that those workers finish, one of them cancelled by `scancel` in the middle of a job.
//!
//! Needs Debian's `slurm-wlm` and `munge` and root (slurmd starts jobs as their user). Without them
//! the test says so and passes only when `HEMOFLUX_REQUIRE_SLURM` is unset; `.ci/run` installs both
//! and sets it, so CI never skips it.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

mod common;
use common::*;

const TOKEN: &str = "slurm-test-token";

/// A program on the PATH or in /usr/sbin.
fn program(name: &str) -> Option<PathBuf> {
    let paths = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&paths)
        .chain(["/usr/sbin".into(), "/usr/bin".into()])
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// The uid and gid of `user`, from /etc/passwd.
fn user_ids(user: &str) -> Option<(u32, u32)> {
    let passwd = std::fs::read_to_string("/etc/passwd").ok()?;
    passwd.lines().find_map(|l| {
        let f: Vec<&str> = l.split(':').collect();
        (f.first() == Some(&user))
            .then(|| Some((f.get(2)?.parse().ok()?, f.get(3)?.parse().ok()?)))?
    })
}

/// Whether this machine can run the cluster; `false` (said on stderr) where it cannot and that is
/// not required.
fn slurm_here() -> bool {
    let mut missing: Vec<String> = [
        "slurmctld",
        "slurmd",
        "sbatch",
        "squeue",
        "scancel",
        "sinfo",
        "munged",
    ]
    .iter()
    .filter(|p| program(p).is_none())
    .map(|p| p.to_string())
    .collect();
    if user_ids("munge").is_none() || !Path::new("/etc/munge/munge.key").is_file() {
        missing.push("the munge user and /etc/munge/munge.key".into());
    }
    let root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    if !root {
        missing.push("root".into());
    }
    if missing.is_empty() {
        return true;
    }
    assert!(
        std::env::var_os("HEMOFLUX_REQUIRE_SLURM").is_none(),
        "HEMOFLUX_REQUIRE_SLURM is set and this machine lacks {missing:?}: install Debian's \
         `slurm-wlm` and `munge` and run as root (`.ci/run` does)"
    );
    eprintln!("SKIPPED: no Slurm cluster can run here (lacking {missing:?})");
    false
}

/// A command of the cluster's, with its configuration.
fn slurm(dir: &Path, name: &str) -> Command {
    let mut c = Command::new(program(name).unwrap());
    c.env("SLURM_CONF", dir.join("slurm.conf"));
    c
}

fn output(mut c: Command) -> String {
    let out = c.stderr(Stdio::inherit()).output().unwrap();
    assert!(out.status.success(), "{c:?}: {:?}", out.status);
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Polls `f` every 200 ms until it gives a value, for at most `secs`.
fn until<T>(secs: u64, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "{what}: not within {secs} s");
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// munged, slurmctld and slurmd of a one-node cluster under `dir`, killed when dropped.
struct Cluster {
    dir: PathBuf,
    daemons: Vec<Proc>,
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
        let (uid, gid) = user_ids("munge").unwrap();
        let munge = dir.join("munge");
        for d in ["munge", "state", "spool", "log"] {
            std::fs::create_dir_all(dir.join(d)).unwrap();
        }
        std::os::unix::fs::chown(&munge, Some(uid), Some(gid)).unwrap();
        let socket = munge.join("munge.socket");
        let munged = Command::new(program("munged").unwrap())
            .args(["--foreground", "--socket"])
            .arg(&socket)
            .arg("--pid-file")
            .arg(munge.join("munged.pid"))
            .arg("--log-file")
            .arg(munge.join("munged.log"))
            .arg("--seed-file")
            .arg(munge.join("seed"))
            .uid(uid)
            .gid(gid)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut daemons = vec![Proc(munged)];
        until(10, "munged's socket", || socket.exists().then_some(()));
        let cpus = std::thread::available_parallelism().map_or(2, |n| n.get().max(2));
        let d = dir.display();
        let conf = format!(
            "ClusterName=hemoflux-test\n\
             SlurmctldHost=localhost\n\
             SlurmctldPort={ctld}\n\
             SlurmdPort={slurmd}\n\
             SlurmUser=root\n\
             AuthType=auth/munge\n\
             AuthInfo=socket={socket}\n\
             CredType=cred/munge\n\
             StateSaveLocation={d}/state\n\
             SlurmdSpoolDir={d}/spool\n\
             SlurmctldPidFile={d}/slurmctld.pid\n\
             SlurmdPidFile={d}/slurmd.pid\n\
             SlurmctldLogFile={d}/log/slurmctld.log\n\
             SlurmdLogFile={d}/log/slurmd.log\n\
             ProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\n\
             JobAcctGatherType=jobacct_gather/none\n\
             MpiDefault=none\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_Core\n\
             SlurmdParameters=config_overrides\n\
             ReturnToService=2\n\
             KillWait=1\n\
             NodeName=localhost CPUs={cpus} State=UNKNOWN\n\
             PartitionName=test Nodes=localhost Default=YES MaxTime=INFINITE State=UP\n",
            ctld = free_port(),
            slurmd = free_port(),
            socket = socket.display(),
        );
        std::fs::write(dir.join("slurm.conf"), conf).unwrap();
        for (daemon, args) in [
            ("slurmctld", vec!["-D", "-i"]),
            ("slurmd", vec!["-D", "-N", "localhost"]),
        ] {
            let child = slurm(dir, daemon)
                .args(&args)
                .arg("-f")
                .arg(dir.join("slurm.conf"))
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            daemons.push(Proc(child));
        }
        let cluster = Cluster {
            dir: dir.to_path_buf(),
            daemons,
        };
        until(60, "the node idle in sinfo", || {
            let mut c = slurm(dir, "sinfo");
            c.args(["-h", "-o", "%t"]);
            let out = c.output().ok()?;
            (String::from_utf8_lossy(&out.stdout).trim() == "idle").then_some(())
        });
        cluster
    }

    /// The array's tasks in state `state` (`squeue -t`; every state squeue lists by default, the
    /// active ones, when `None`), as `JOB_TASK` ids; `None` when squeue did not answer.
    fn tasks(&self, job: &str, state: Option<&str>) -> Option<Vec<String>> {
        let mut c = slurm(&self.dir, "squeue");
        c.args(["-h", "-r", "-j", job, "-o", "%i"]);
        if let Some(state) = state {
            c.args(["-t", state]);
        }
        let out = c.stderr(Stdio::null()).output().ok()?;
        out.status.success().then(|| {
            String::from_utf8_lossy(&out.stdout)
                .lines()
                .map(str::to_string)
                .collect()
        })
    }

    /// Kills every process started under this cluster's configuration (its environment names this
    /// cluster's slurm.conf): what a cancel left behind when the controller no longer answered.
    fn kill_strays(&self) {
        let mine = format!("SLURM_CONF={}", self.dir.join("slurm.conf").display());
        let Ok(procs) = std::fs::read_dir("/proc") else {
            return;
        };
        for entry in procs.flatten() {
            let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let Ok(env) = std::fs::read(entry.path().join("environ")) else {
                continue;
            };
            if pid != std::process::id() && env.split(|&b| b == 0).any(|v| v == mine.as_bytes()) {
                let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            }
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Every job of the partition cancelled and gone (slurmstepd outlives slurmd, and with it
        // the workers), then the daemons last to first: slurmd, slurmctld, munged.
        let _ = slurm(&self.dir, "scancel")
            .args(["--partition", "test"])
            .status();
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut gone = false;
        while !gone && Instant::now() < deadline {
            let out = slurm(&self.dir, "squeue").arg("-h").output();
            gone = out.is_ok_and(|o| o.status.success() && o.stdout.is_empty());
            std::thread::sleep(Duration::from_millis(200));
        }
        while let Some(p) = self.daemons.pop() {
            drop(p);
        }
        if !gone {
            self.kill_strays();
        }
    }
}

/// docs/cluster.md's Slurm array script, as written there.
fn the_documented_script() -> String {
    let doc = include_str!("../docs/cluster.md");
    let section = doc
        .split("## Slurm job array")
        .nth(1)
        .expect("docs/cluster.md has its Slurm section");
    let script = section
        .split("```bash\n")
        .nth(1)
        .and_then(|s| s.split("```").next())
        .expect("the section's bash block");
    assert!(script.contains("exec hemoflux-worker"), "{script}");
    script.to_string()
}

fn call(method: &str, url: &str, body: Option<&Value>) -> (u16, Value) {
    rt().block_on(async {
        let client = reqwest::Client::new();
        let mut r = match method {
            "POST" => client.post(url),
            _ => client.get(url),
        }
        .bearer_auth(TOKEN);
        if let Some(b) = body {
            r = r.json(b);
        }
        let r = r.send().await.unwrap();
        (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
    })
}

#[test]
fn a_slurm_array_of_workers_finishes_a_sweep_and_a_cancelled_task_loses_nothing() {
    if !slurm_here() {
        return;
    }
    let began = Instant::now();
    let dir = scratch("slurm");
    // The coordinator outlives the cluster (dropped after it), so that cancelled workers find it.
    let (_c, url) = coordinator(
        &dir.join("db.sqlite"),
        free_port(),
        &["--token", TOKEN, "--lease-seconds", "3"],
    );
    let cluster = Cluster::start(&dir);
    let started = began.elapsed();
    // Four probe jobs of about 27 s each on a 2-core machine: five times what Slurm takes here from
    // scancel's SIGTERM to its SIGKILL (KillWait = 1 s; about 5 s in slurmd's log), so that the
    // cancelled worker dies inside its job.
    let (status, created) = call(
        "POST",
        &format!("{url}/v1/sweeps"),
        Some(&json!({"kind": "probe", "work": [2000], "seed": [1, 2, 3, 4], "name": "slurm"})),
    );
    assert_eq!(status, 201, "{created}");
    let sweep = created["id"].as_i64().unwrap();

    // The script as documented; the environment gives it the coordinator, the token file and the
    // worker binary, as a user's login environment would.
    std::fs::write(dir.join("workers.sh"), the_documented_script()).unwrap();
    std::fs::write(dir.join(".hemoflux-token"), TOKEN).unwrap();
    let bin = worker_bin().parent().unwrap().to_path_buf();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut sbatch = slurm(&dir, "sbatch");
    sbatch
        .args(["--parsable", "--array=0-1"])
        .arg(format!("--output={}/task-%A_%a.out", dir.display()))
        .arg(dir.join("workers.sh"))
        .current_dir(&dir)
        .env("HOME", &dir)
        .env("PATH", path)
        .env("HEMOFLUX_SERVER", &url);
    let job = output(sbatch).trim().to_string();
    let first = format!("{job}_0");
    let other = format!("slurm-{job}-1");

    // Both tasks run and both workers hold a job; then the first task is cancelled mid-job.
    until(60, "both tasks running", || {
        (cluster.tasks(&job, Some("R"))?.len() == 2).then_some(())
    });
    // The first worker's job, caught as it starts a new one (so that the cancel lands seconds
    // before that job would end, not after).
    let job_of_first = || {
        let (_, w) = call("GET", &format!("{url}/v1/workers"), None);
        let workers = w["workers"].as_array()?.clone();
        let busy = workers.iter().filter(|w| w["state"] == "busy").count();
        let first = workers
            .iter()
            .find(|w| w["name"] == format!("slurm-{job}-0").as_str())?;
        Some((busy, first["job"].as_str().map(str::to_string)))
    };
    let held = until(60, "both workers busy", || match job_of_first() {
        Some((2, Some(j))) => Some(j),
        _ => None,
    });
    let victim = until(60, "the first worker's next job", || match job_of_first() {
        Some((_, Some(j))) if j != held => Some(j),
        _ => None,
    });
    let mut scancel = slurm(&dir, "scancel");
    scancel.arg(&first);
    output(scancel);
    until(30, "the cancelled task gone", || {
        cluster
            .tasks(&job, None)?
            .iter()
            .all(|t| t != &first)
            .then_some(())
    });

    // The sweep finishes on the other task's worker: every job done once, the cancelled one after
    // its lease expired, by the worker that Slurm still runs.
    until(240, "the sweep complete", || {
        let (_, s) = call("GET", &format!("{url}/v1/sweeps/{sweep}"), None);
        (s["complete"] == true).then_some(())
    });
    let finished = began.elapsed();
    let (_, s) = call("GET", &format!("{url}/v1/sweeps/{sweep}"), None);
    assert_eq!(s["counts"]["done"], 4, "{s}");
    let (_, results) = call("GET", &format!("{url}/v1/sweeps/{sweep}/results"), None);
    let results = results["results"].as_array().unwrap().clone();
    assert_eq!(results.len(), 4);
    for r in &results {
        let worker = r["worker"].as_str().unwrap();
        assert!(
            worker.starts_with(&format!("slurm-{job}-")),
            "every result from a worker Slurm started: {r}"
        );
    }
    let redone = results
        .iter()
        .find(|r| r["job_id"] == victim.as_str())
        .expect("the cancelled worker's job has a result");
    assert_eq!(redone["worker"], other.as_str(), "{redone}");
    let (_, jobs) = call("GET", &format!("{url}/v1/jobs?state=done&limit=1000"), None);
    let attempts = jobs["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["id"] == victim.as_str())
        .map(|j| j["attempts"].as_i64().unwrap());
    assert_eq!(
        attempts,
        Some(2),
        "leased twice: by the cancelled task, then by the other"
    );
    let metrics = rt().block_on(async { metric(&url, "hemoflux_results_total").await });
    assert_eq!(metrics, 4.0, "no job computed into two results");

    let mut scancel = slurm(&dir, "scancel");
    scancel.arg(&job);
    output(scancel);
    until(30, "the array gone", || {
        cluster.tasks(&job, None)?.is_empty().then_some(())
    });
    eprintln!(
        "slurm: cluster up in {:.1} s, the sweep done {:.1} s after the start",
        started.as_secs_f64(),
        finished.as_secs_f64()
    );
}
