// The hemoflux dashboard: reads the coordinator's API and draws it (docs/api.md "Dashboard").
//
// Every string that came from a request, a worker or a job is put on the page as text
// (`textContent` through `el`), never parsed as markup; the page's policy
// (Content-Security-Policy) runs no inline script either. Views are read again every POLL_MS.
"use strict";

const POLL_MS = 2000;
const UM_PER_A = 2.82;

const FETCH_TIMEOUT_MS = 10000;

let generation = 0;
let timer = null;
// What the page shows now: the view's data as read, so that an unchanged poll leaves the page
// (its selection, focus and figures) alone.
let shown = null;
// The coordinator's last answer to a cancel or retry, by study.
const answers = new Map();

// An element with attributes and children; strings become text nodes.
function el(tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v !== null && v !== undefined) node.setAttribute(k, String(v));
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

async function getJson(path) {
  const r = await fetch(path, {
    headers: { Accept: "application/json" },
    signal: AbortSignal.timeout(FETCH_TIMEOUT_MS),
  });
  const body = await r.json().catch(() => null);
  if (!r.ok) {
    const why = body && body.error ? body.error : r.statusText;
    throw new Error(`${path}: ${r.status} ${why}`);
  }
  return body;
}

// The last `keep` entries of a listing (the newest): one read of one entry for the total, then
// one of the page.
async function newest(path, key, keep, query) {
  const q = query ? `${query}&` : "";
  const first = await getJson(`${path}?${q}limit=1`);
  if (first.total <= 1) return first[key];
  const page = await getJson(`${path}?${q}offset=${Math.max(0, first.total - keep)}&limit=${keep}`);
  return page[key];
}

function token() {
  return document.getElementById("token").value.trim();
}

async function post(path) {
  const headers = { "Content-Type": "application/json" };
  if (token()) headers.Authorization = `Bearer ${token()}`;
  const r = await fetch(path, {
    method: "POST", headers, body: "{}", signal: AbortSignal.timeout(FETCH_TIMEOUT_MS),
  });
  const body = await r.json().catch(() => ({}));
  return { ok: r.ok, status: r.status, body };
}

function state(s) {
  return el("span", { class: `state state-${s}` }, s);
}

function num(v, digits) {
  return typeof v === "number" && Number.isFinite(v) ? v.toFixed(digits) : "–";
}

function when(ms) {
  return typeof ms === "number"
    ? `${new Date(ms).toISOString().replace("T", " ").slice(0, 19)} UTC` : "–";
}

function duration(s) {
  if (typeof s !== "number" || !Number.isFinite(s)) return "–";
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 5400) return `${Math.round(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

function ago(ms) {
  return typeof ms === "number" ? `${duration((Date.now() - ms) / 1000)} ago` : "–";
}

function progress(counts, total) {
  const done = counts.done + counts.failed + counts.cancelled;
  return el("td", { class: "bar" },
    el("progress", { max: Math.max(total, 1), value: done }),
    ` ${counts.done} / ${total}`);
}

function table(head, rows, empty) {
  if (rows.length === 0) return el("p", { class: "muted" }, empty);
  return el("table", {},
    el("thead", {}, el("tr", {}, head.map((h) => el("th", {}, h)))),
    el("tbody", {}, rows));
}

function label(request) {
  return request && typeof request.name === "string" ? request.name : "";
}

function studyAbout(r) {
  const ht = (r.ht || []).map((h) => `${Math.round(h * 1000) / 10} %`).join(", ");
  const trace = r.trace ? `, trace ${r.trace.species}` : "";
  return `L_z = ${r.lz} a, Ca = ${r.ca}, ${r.fidelity}, Ht ${ht}${trace}`;
}

async function overviewData() {
  const [studies, sweeps, workers, failed] = await Promise.all([
    newest("/v1/studies", "studies", 100),
    newest("/v1/sweeps", "sweeps", 100),
    getJson("/v1/workers"),
    newest("/v1/jobs", "jobs", 20, "state=failed"),
  ]);
  return { studies, sweeps, workers, failed };
}

function overview({ studies, sweeps, workers, failed }) {
  const running = studies.filter((s) => s.state === "running").length;
  const view = el("main", { id: "view", "data-view": "overview", "data-studies": studies.length,
    "data-running": running },
  el("h1", {}, "Studies"),
  table(["id", "name", "state", "progress", "running", "queued", "failed", "channel", "submitted", "error"],
    studies.slice().reverse().map((s) => el("tr", { "data-study": s.id },
      el("td", { class: "num" }, el("a", { href: `#/studies/${s.id}` }, String(s.id))),
      el("td", { class: "name" }, label(s.request)),
      el("td", {}, state(s.state)),
      progress(s.counts, s.total),
      el("td", { class: "num" }, s.counts.leased),
      el("td", { class: "num" }, s.counts.queued),
      el("td", { class: "num" }, s.counts.failed),
      el("td", {}, studyAbout(s.request)),
      el("td", {}, when(s.created_ms)),
      el("td", { class: "message" }, s.error ? s.error.slice(0, 160) : ""))),
    "No study yet: submit one with `hemoflux study FILE.json` or POST /v1/studies."),
  el("h2", {}, "Sweeps"),
  table(["id", "name", "kind", "state", "progress", "running", "queued", "failed", "cancelled"],
    sweeps.slice().reverse().map((s) => el("tr", { "data-sweep": s.id },
      el("td", { class: "num" }, s.id),
      el("td", { class: "name" }, label(s.request)),
      el("td", {}, s.kind),
      el("td", {}, state(s.cancelled ? "cancelled" : s.complete ? "complete" : "running")),
      progress(s.counts, s.total),
      el("td", { class: "num" }, s.counts.leased),
      el("td", { class: "num" }, s.counts.queued),
      el("td", { class: "num" }, s.counts.failed),
      el("td", { class: "num" }, s.counts.cancelled))),
    "No sweep yet."),
  el("h2", {}, `Workers (${workers.busy} busy, ${workers.idle} idle, ${workers.silent} silent)`),
  table(["name", "host", "state", "job", "last request", "lease expires"],
    workers.workers.map((w) => el("tr", { "data-worker": w.name },
      el("td", { class: "name" }, w.name),
      el("td", {}, w.host || ""),
      el("td", {}, state(w.state)),
      el("td", { class: "message" }, w.job ? w.job.slice(0, 12) : ""),
      el("td", {}, ago(w.last_request_ms)),
      el("td", {}, when(w.lease_expires_ms)))),
    "No worker has connected: start one with `hemoflux-worker --server URL`."),
  el("h2", {}, "Failed jobs (the last 20 created)"),
  table(["job", "what", "attempts", "worker", "message"],
    failed.slice().reverse().map((j) => el("tr", {},
      el("td", { class: "message" }, j.id.slice(0, 12)),
      el("td", {}, j.label),
      el("td", { class: "num" }, j.attempts),
      el("td", {}, j.worker || ""),
      el("td", { class: "message" }, j.error || ""))),
    "No job has failed."));
  return view;
}

// An <img> of a study's figure; `version` (the study's solves) changes its URL when the study is
// solved again.
function figure(id, name, caption, version) {
  const src = `/v1/studies/${id}/figures/${name}?v=${version}`;
  const img = el("img", { src, alt: caption, "data-figure": name });
  const node = el("figure", {}, img, el("figcaption", {}, caption));
  img.addEventListener("load", () => img.setAttribute("data-loaded", "1"));
  img.addEventListener("error", () => {
    img.setAttribute("data-loaded", "0");
    node.replaceChildren(el("figcaption", {}, `${caption}: not available`));
  });
  return node;
}

function interval(u, key, digits) {
  const q = u && u.quantities && u.quantities[key];
  return q ? `${num(q.low, digits)} – ${num(q.high, digits)}` : "";
}

function summaries(list) {
  const bands = list.some((s) => s.uncertainty && s.uncertainty.quantities);
  const rows = list.map((s) => el("tr", { "data-ht": s.ht },
    el("td", { class: "num" }, `${Math.round(s.ht * 1000) / 10} %`),
    el("td", { class: "num" }, num(s.cfl_thickness_a, 3)),
    el("td", { class: "num" }, num(s.cfl_thickness_um, 2)),
    bands ? el("td", { class: "num" }, interval(s.uncertainty, "cfl_thickness_um", 2)) : null,
    el("td", { class: "num" }, num(s.centerline_phi, 3)),
    bands ? el("td", { class: "num" }, interval(s.uncertainty, "centerline_phi", 3)) : null,
    el("td", { class: "num" }, num(s.first_peak_z_a, 2)),
    el("td", { class: "num" }, num(s.d_bar, 4)),
    el("td", { class: "message" }, (s.warnings || []).length ? `${s.warnings.length} warning(s): ${s.warnings[0]}` : "")));
  const head = ["Ht", "l (a)", "l (µm)", bands ? "l 90 % (µm)" : null, "centerline φ",
    bands ? "φ 90 %" : null, "first peak z (a)", "D̄", "warnings"].filter((h) => h !== null);
  return table(head, rows, "No hematocrit solved.");
}

// An adaptive study's rounds: the widest interval after each, and what it promoted.
function refinement(a) {
  const t = a.target || {};
  const end = a.stopped ? ` — ${a.stopped}` : "";
  const promoted = (r) => (r.promoted || []).map((p) =>
    `${p.input} → ${p.spec.fidelity}${p.spec.phase ? ` phase ${p.spec.phase}` : ""}`).join("; ");
  const rows = (a.rounds || []).map((r) => el("tr", { "data-round": r.round },
    el("td", { class: "num" }, r.round),
    el("td", { class: "num" }, r.jobs),
    el("td", { class: "num" }, num(r.core_hours, 2)),
    el("td", { class: "num" }, num(r.half_width, 3)),
    el("td", { class: "num" }, r.evaluated_at_ht == null ? "–" : `${Math.round(r.evaluated_at_ht * 1000) / 10} %`),
    el("td", { class: "message" }, promoted(r))));
  return [el("h2", {}, `Refinement: ${t.quantity} to ± ${t.tolerance}${end}`),
    table(["round", "jobs", "core-hours", "widest 90 % half-width", "at Ht", "promoted"], rows,
      "No round has ended yet: the grid's jobs are running.")];
}

function tablePairs(request) {
  const species = request.trace && request.trace.species;
  if (species === "platelet") return ["cc", "cp", "pc", "pp"];
  if (species === "sphere") return ["cc", "cs", "sc"];
  return ["cc"];
}

async function studyData(id) {
  return getJson(`/v1/studies/${id}`);
}

// Sends a cancel or retry, keeps the coordinator's answer for the study's view, and reads again.
async function act(button, id, verb) {
  button.disabled = true;
  let said;
  try {
    const a = await post(`/v1/studies/${id}/${verb}`);
    said = a.ok ? `${verb}: ${JSON.stringify(a.body)}`
      : a.status === 401 ? `${verb} refused: the coordinator asks for its admin token (field above)`
        : `${verb} refused (${a.status}): ${a.body.error || ""}`;
  } catch (e) {
    said = `${verb} not sent: ${e.message}`;
  }
  answers.set(String(id), said);
  shown = null;
  schedule(0);
}

function study(s) {
  const r = s.request;
  const c = s.counts;
  const actions = el("p", { class: "actions" });
  const ended = s.state === "failed" || s.state === "cancelled";
  for (const [verb, allowed] of [["cancel", s.state === "running"], ["retry", ended && s.solves === 0]]) {
    if (!allowed) continue;
    const b = el("button", { type: "button", "data-action": verb }, `${verb} study ${s.id}`);
    b.addEventListener("click", () => act(b, s.id, verb));
    actions.append(b);
  }
  actions.append(el("span", { class: "muted", id: "action-answer" }, answers.get(String(s.id)) || ""));
  const facts = el("dl", { class: "facts" },
    el("dt", {}, "channel"), el("dd", {}, studyAbout(r)),
    el("dt", {}, "D̄"), el("dd", {}, r.d_bar),
    el("dt", {}, "jobs"), el("dd", {}, `${c.done} done, ${c.leased} running, ${c.queued} queued, ${c.failed} failed, ${c.cancelled} cancelled of ${s.total}`),
    el("dt", {}, "progress"), el("dd", {}, el("progress", { max: Math.max(s.total, 1), value: c.done + c.failed + c.cancelled })),
    el("dt", {}, "ETA at one worker"), el("dd", {}, s.eta_seconds === null ? "–" : duration(s.eta_seconds)),
    el("dt", {}, "live workers"), el("dd", {}, s.live_workers),
    el("dt", {}, "profile solves"), el("dd", {}, s.solves));
  const sweepRows = (s.sweeps || []).map((w) => el("tr", {},
    el("td", {}, w.role),
    el("td", { class: "num" }, w.sweep),
    progress(w.counts, w.counts.done + w.counts.leased + w.counts.queued + w.counts.failed + w.counts.cancelled),
    el("td", { class: "num" }, w.counts.leased),
    el("td", { class: "num" }, w.counts.queued),
    el("td", { class: "num" }, w.counts.failed)));
  const view = el("main", { id: "view", "data-view": "study", "data-study": s.id, "data-state": s.state,
    "data-done": c.done, "data-total": s.total },
  el("p", {}, el("a", { href: "#/" }, "← all studies")),
  el("h1", {}, `Study ${s.id} `, state(s.state), " ", el("span", { class: "name" }, label(r))),
  facts,
  s.hint ? el("p", { class: "hint" }, s.hint) : null,
  s.error ? el("p", { class: "error" }, s.error) : null,
  actions,
  el("h2", {}, "Sweeps"),
  table(["role", "sweep", "progress", "running", "queued", "failed"], sweepRows, "No sweep."));
  if (s.adaptive) view.append(...refinement(s.adaptive));
  if (s.summaries) {
    view.append(el("h2", {}, `Profiles (lift law ξ = ${num(s.lift && s.lift.xi, 4)}, α = ${num(s.lift && s.lift.alpha, 3)}; 1 a = ${UM_PER_A} µm)`),
      summaries(s.summaries));
    if ((s.failed || []).length) {
      view.append(table(["Ht", "why it did not solve"], s.failed.map((f) => el("tr", {},
        el("td", { class: "num" }, `${Math.round(f.ht * 1000) / 10} %`),
        el("td", { class: "message" }, f.error))), ""));
    }
    view.append(el("div", { class: "figures" },
      figure(s.id, "profile", "RBC volume fraction (and trace) across the channel", s.solves),
      figure(s.id, "lift", "the lift run and the fitted law", s.solves),
      tablePairs(r).map((p) => figure(s.id, `table-${p}`, `Δ table ${p}`, s.solves))));
  }
  return view;
}

// An error in place of the view, for a study that does not exist or a coordinator that failed.
function failure(message) {
  return el("main", { id: "view", "data-view": "error" },
    el("p", {}, el("a", { href: "#/" }, "← all studies")),
    el("p", { class: "error" }, message));
}

async function render(gen) {
  const hash = location.hash || "#/";
  const m = hash.match(/^#\/studies\/(\d+)$/);
  const status = document.getElementById("status");
  let data;
  try {
    data = m ? await studyData(m[1]) : await overviewData();
  } catch (e) {
    if (gen !== generation) return;
    status.textContent = `not updated: ${e.message}`;
    if (m && /: 404 /.test(e.message)) {
      shown = null;
      document.getElementById("view").replaceWith(failure(e.message));
    }
    return;
  }
  if (gen !== generation) return;
  const key = JSON.stringify([hash, data]);
  if (key !== shown) {
    document.getElementById("view").replaceWith(m ? study(data) : overview(data));
    shown = key;
  }
  status.textContent = `updated ${new Date().toLocaleTimeString()}`;
}

function schedule(ms) {
  clearTimeout(timer);
  timer = setTimeout(async () => {
    const gen = ++generation;
    await render(gen);
    if (gen === generation) schedule(POLL_MS);
  }, ms);
}

document.addEventListener("DOMContentLoaded", () => {
  const t = document.getElementById("token");
  t.value = sessionStorage.getItem("hemoflux-token") || "";
  t.addEventListener("change", () => sessionStorage.setItem("hemoflux-token", t.value.trim()));
  window.addEventListener("hashchange", () => { shown = null; schedule(0); });
  schedule(0);
});
