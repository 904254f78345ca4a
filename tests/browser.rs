//! The dashboard in a real browser: headless Chromium (Debian's `chromium`) loads the page a
//! coordinator serves at `/`, runs its script against the live API, and the test reads the document
//! the browser built (`--dump-dom`) and its screenshots.
//!
//! Chromium is found as `HEMOFLUX_CHROMIUM`, else `chromium`, `chromium-browser` or `google-chrome`
//! on the PATH. Without one these tests say so and pass only when `HEMOFLUX_REQUIRE_BROWSER` is
//! unset; `.ci/run` installs Chromium and sets it, so CI never skips them.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::json;

mod common;
use common::*;

/// The browser, or `None` (said on stderr) where there is none and none is required.
fn chromium() -> Option<PathBuf> {
    let named = std::env::var_os("HEMOFLUX_CHROMIUM").map(PathBuf::from);
    let found = named.or_else(|| {
        ["chromium", "chromium-browser", "google-chrome"]
            .iter()
            .find_map(|name| {
                std::env::var_os("PATH").and_then(|paths| {
                    std::env::split_paths(&paths)
                        .map(|dir| dir.join(name))
                        .find(|p| p.is_file())
                })
            })
    });
    if found.is_none() {
        assert!(
            std::env::var_os("HEMOFLUX_REQUIRE_BROWSER").is_none(),
            "HEMOFLUX_REQUIRE_BROWSER is set and no Chromium was found: install Debian's \
             `chromium` (`.ci/run` does) or name it in HEMOFLUX_CHROMIUM"
        );
        eprintln!(
            "SKIPPED: no Chromium on this machine (install Debian's `chromium`, or run `.ci/run`)"
        );
    }
    found
}

/// Runs headless Chromium on `url` with its own profile under `dir`, letting the page's script run
/// for `budget_ms` of virtual time (network waits do not count), with `extra` arguments.
fn browse(browser: &Path, dir: &Path, url: &str, budget_ms: u32, extra: &[String]) -> String {
    let profile = dir.join(format!("profile-{}", now_ms()));
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--hide-scrollbars",
            &format!("--user-data-dir={}", profile.display()),
            &format!("--virtual-time-budget={budget_ms}"),
        ])
        .args(extra)
        .arg(url)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .expect("chromium runs");
    assert!(out.status.success(), "chromium on {url}: {:?}", out.status);
    let _ = std::fs::remove_dir_all(&profile);
    String::from_utf8(out.stdout).expect("the document is UTF-8")
}

/// The document as the page's script left it.
fn dom(browser: &Path, dir: &Path, url: &str) -> String {
    browse(browser, dir, url, 5000, &["--dump-dom".to_string()])
}

/// A screenshot of `url` at `width` × `height` into `path`, checked to be a PNG of some size, and
/// copied into `HEMOFLUX_SCREENSHOTS` when that names a directory (how docs/figures gets them; a
/// relative one is taken from the server package's directory, where cargo runs the test).
fn screenshot(browser: &Path, dir: &Path, url: &str, path: &Path, size: (u32, u32)) {
    browse(
        browser,
        dir,
        url,
        5000,
        &[
            format!("--screenshot={}", path.display()),
            format!("--window-size={},{}", size.0, size.1),
        ],
    );
    let png = std::fs::read(path).expect("the screenshot was written");
    assert!(
        png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 20_000,
        "{}: {} bytes, not a page's screenshot",
        path.display(),
        png.len()
    );
    if let Some(out) = std::env::var_os("HEMOFLUX_SCREENSHOTS") {
        let out = PathBuf::from(out);
        std::fs::create_dir_all(&out).unwrap();
        std::fs::copy(path, out.join(path.file_name().unwrap())).unwrap();
    }
}

/// The value of attribute `name` on the page's `<main id="view">`.
fn view_attr(dom: &str, name: &str) -> Option<String> {
    let start = dom.find("<main id=\"view\"")?;
    let tag = &dom[start..start + dom[start..].find('>')?];
    let at = tag.find(&format!(" {name}=\""))? + name.len() + 3;
    Some(tag[at..at + tag[at..].find('"')?].to_string())
}

#[test]
fn the_dashboard_follows_a_running_study_to_its_profile_in_a_real_browser() {
    let Some(browser) = chromium() else { return };
    let dir = scratch("dashboard");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), free_port(), &[]);
    let study = json!({
        "name": "dashboard: a lift to t* = 8 and one quick pass",
        "lz": 12, "ca": 1, "fidelity": "draft", "ht": [0.1, 0.2], "d_bar": 0.05,
        "grid": {"lift_z0": [2], "t_star_max": 8, "z0": [4], "dy": [0], "dz": [2.5], "dx": 4, "dx_end": 4}
    });
    let id = rt().block_on(async {
        let (status, created) = post(&url, "/v1/studies", &study).await;
        assert_eq!(status, 201, "{created}");
        created["id"].as_i64().unwrap()
    });
    let page = format!("{url}/#/studies/{id}");

    // No worker yet: the overview lists the study as running, and its view says why nothing moves.
    let overview = dom(&browser, &dir, &format!("{url}/"));
    assert_eq!(
        view_attr(&overview, "data-view").as_deref(),
        Some("overview")
    );
    assert_eq!(view_attr(&overview, "data-running").as_deref(), Some("1"));
    assert!(overview.contains("dashboard: a lift to t* = 8 and one quick pass"));
    let waiting = dom(&browser, &dir, &page);
    assert_eq!(
        view_attr(&waiting, "data-state").as_deref(),
        Some("running")
    );
    assert_eq!(view_attr(&waiting, "data-done").as_deref(), Some("0"));
    assert_eq!(view_attr(&waiting, "data-total").as_deref(), Some("2"));
    assert!(
        waiting.contains("no worker has asked for work"),
        "the view tells that no worker is connected"
    );

    // One worker runs the two jobs one after the other; the page, loaded again and again as a
    // user's would poll, shows the count of done jobs rising through 1 to the end.
    let _w = worker(&url, "w1", &["--max-idle", "120"]);
    let deadline = Instant::now() + Duration::from_secs(600);
    let mut seen = Vec::new();
    let done_view = loop {
        let d = dom(&browser, &dir, &page);
        let done: i64 = view_attr(&d, "data-done").unwrap().parse().unwrap();
        if seen.last() != Some(&done) {
            seen.push(done);
            if done == 1 {
                screenshot(
                    &browser,
                    &dir,
                    &page,
                    &dir.join("dashboard-study-running.png"),
                    (1280, 720),
                );
                screenshot(
                    &browser,
                    &dir,
                    &format!("{url}/"),
                    &dir.join("dashboard-overview.png"),
                    (1280, 720),
                );
            }
        }
        if view_attr(&d, "data-state").as_deref() != Some("running") {
            break d;
        }
        assert!(
            Instant::now() < deadline,
            "the study did not end in 600 s: {seen:?}"
        );
        std::thread::sleep(Duration::from_millis(500));
    };
    assert!(
        seen.windows(2).all(|w| w[0] < w[1]) && seen.contains(&1) && seen.last() == Some(&2),
        "done jobs as the page showed them: {seen:?}"
    );

    // The end: the profile's summary numbers with their units, and every figure loaded.
    assert_eq!(
        view_attr(&done_view, "data-state").as_deref(),
        Some("done"),
        "{done_view}"
    );
    for ht in ["0.1", "0.2"] {
        assert!(
            done_view.contains(&format!("<tr data-ht=\"{ht}\">")),
            "a row of summaries for Ht {ht}"
        );
    }
    assert!(done_view.contains("l (µm)"));
    for figure in ["profile", "lift", "table-cc"] {
        assert!(
            done_view.contains(&format!("data-figure=\"{figure}\" data-loaded=\"1\"")),
            "the {figure} figure loaded: {done_view}"
        );
    }
    screenshot(
        &browser,
        &dir,
        &page,
        &dir.join("dashboard-study-done.png"),
        (1280, 1500),
    );

    // The figures on their own: SVG under a policy that runs nothing.
    rt().block_on(async {
        for figure in ["profile", "lift", "table-cc"] {
            let r = reqwest::get(format!("{url}/v1/studies/{id}/figures/{figure}"))
                .await
                .unwrap();
            assert_eq!(r.status().as_u16(), 200, "{figure}");
            assert_eq!(r.headers()["content-type"], "image/svg+xml");
            assert!(r.headers()["content-security-policy"]
                .to_str()
                .unwrap()
                .starts_with("default-src 'none'"));
            assert!(r.text().await.unwrap().starts_with("<svg"));
        }
        let r = reqwest::get(format!("{url}/v1/studies/{id}/figures/table-pp"))
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 404);
        let why: serde_json::Value = r.json().await.unwrap();
        assert!(
            why["error"].as_str().unwrap().contains("table-cc"),
            "a missing figure names those the study has: {why}"
        );
    });
}

#[test]
fn hostile_strings_on_the_dashboard_render_as_text() {
    let Some(browser) = chromium() else { return };
    let dir = scratch("dashboard-hostile");
    let (_c, url) = coordinator(&dir.join("db.sqlite"), free_port(), &[]);
    let hostile = r#"<script>document.title="owned"</script><img src=x onerror="document.title='owned'">&amp;"#;
    rt().block_on(async {
        // Names a label may not be: refused naming the field, nothing stored.
        for (name, why) in [
            (json!("a\u{7}bell"), "control character"),
            (json!("x".repeat(201)), "201 characters"),
            (json!("abc\u{202e}fed"), "invisible character U+202E"),
            (json!(7), "invalid type"),
        ] {
            let body = json!({"kind": "probe", "work": [0.001], "seed": [1], "name": name});
            let (status, answer) = post(&url, "/v1/sweeps", &body).await;
            assert_eq!(status, 422, "{answer}");
            assert_eq!(answer["field"], "name", "{answer}");
            assert!(answer["error"].as_str().unwrap().contains(why), "{answer}");
        }
        let none = get(&url, "/v1/sweeps").await;
        assert_eq!(none["total"], 0, "nothing was stored: {none}");

        // Leased first (priority 10), so that the failure below is a probe job's.
        let sweep = json!({"kind": "probe", "work": [0.001], "seed": [1, 2], "name": hostile, "priority": 10});
        let (status, created) = post(&url, "/v1/sweeps", &sweep).await;
        assert_eq!(status, 201, "{created}");
        let study = json!({
            "name": hostile, "lz": 12, "ca": 1, "fidelity": "draft", "ht": [0.1],
            "grid": {"lift_z0": [2], "t_star_max": 8, "z0": [4], "dy": [0], "dz": [2.5], "dx": 4, "dx_end": 4}
        });
        let (status, created) = post(&url, "/v1/studies", &study).await;
        assert_eq!(status, 201, "{created}");
        let listed = get(&url, "/v1/sweeps").await;
        assert_eq!(listed["sweeps"][0]["request"]["name"], hostile);
        // A worker's failure message, as hostile, on the overview's failed jobs.
        let (status, lease) = post(&url, "/v1/worker/lease", &json!({"worker": "w", "host": "h"})).await;
        assert_eq!(status, 200, "{lease}");
        assert_eq!(lease["spec"]["kind"], "probe", "{lease}");
        let failure = json!({"job_id": lease["job_id"], "lease_token": lease["lease_token"],
                             "message": hostile, "retryable": false});
        let (status, answer) = post(&url, "/v1/worker/fail", &failure).await;
        assert_eq!(status, 200, "{answer}");
    });
    // As text: the serialized document holds the name escaped, no element it spelled out, and the
    // title the page set.
    let escaped = "&lt;script&gt;document.title=\"owned\"&lt;/script&gt;&lt;img src=x \
                   onerror=\"document.title='owned'\"&gt;&amp;amp;";
    // On the overview: the study's name, the sweep's and the failure message.
    for (page, times) in [(format!("{url}/"), 3), (format!("{url}/#/studies/1"), 1)] {
        let d = dom(&browser, &dir, &page);
        assert!(view_attr(&d, "data-view").is_some(), "the page drew: {d}");
        assert_eq!(
            d.matches(escaped).count(),
            times,
            "{page}: the names (and the failure message) shown as text: {d}"
        );
        assert!(
            d.contains("<title>hemoflux</title>"),
            "{page}: no script ran"
        );
        assert!(!d.contains("<img src=\"x\""), "{page}: no element was made");
        assert_eq!(
            d.matches("<script").count(),
            1,
            "{page}: only the page's own script"
        );
    }
}
