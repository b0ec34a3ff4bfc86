// The metabench dashboard: bench status and devices, the e-stop, the queue, recent runs, the running run's
// live force-position curve and progress, and a run's page (results and report picture). Plain JavaScript,
// served by metabenchd itself; it talks only to the daemon's own API (README "Dashboard").
"use strict";

const csrfToken = document.querySelector('meta[name="csrf-token"]').content;
const kStatusEveryMs = 1000;
const kRunsEveryMs = 2000;
const kLabEveryMs = 5000;
const kMaxPlotPoints = 4000;  // the browser keeps at most this many points of a live curve

// ---- talking to the daemon ----

class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

// GET or POST a JSON endpoint below /api/v1. A POST carries the session's CSRF token.
async function api(path, { method = "GET", body } = {}) {
  const init = { method, credentials: "same-origin", headers: {} };
  if (method === "POST") {
    init.headers["X-CSRF-Token"] = csrfToken;
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body || {});
  }
  const res = await fetch("/api/v1" + path, init);
  const reply = await res.json().catch(() => null);
  if (!res.ok) {
    const message = reply && reply.error ? reply.error.message : `HTTP ${res.status}`;
    throw new ApiError(res.status, message);
  }
  return reply;
}

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

// ---- small DOM helpers ----

const $ = (id) => document.getElementById(id);

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (key === "class") node.className = value;
    else node.setAttribute(key, value);
  }
  for (const child of children) node.append(child instanceof Node ? child : String(child ?? ""));
  return node;
}

function fillTable(table, rows) {
  const body = table.tBodies[0];
  body.replaceChildren(...rows.map((cells) => el("tr", {}, ...cells.map((c) => el("td", {}, c)))));
}

function fillFacts(dl, facts) {
  dl.replaceChildren();
  for (const [name, value] of facts) dl.append(el("dt", {}, name), el("dd", {}, value));
}

function number(v, digits = 4) {
  if (v === null || v === undefined || Number.isNaN(v)) return "";
  if (typeof v !== "number") return String(v);
  return Number.isInteger(v) ? String(v) : v.toPrecision(digits);
}

function showMessage(text) {
  const bar = $("message");
  bar.textContent = text;
  bar.hidden = !text;
}

function duration(s) {
  if (s === null || s === undefined) return "";
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 5400) return `${Math.round(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

// "2026-12-20T01:40:32.886Z" -> "2026-12-20 01:40:32 UTC"
function timestamp(text) {
  return text ? text.replace("T", " ").replace(/\.\d+Z$/, " UTC") : "";
}

function runLink(id) {
  return el("a", { href: `/runs/${id}` }, `#${id}`);
}

function stateBadge(state) {
  return el("span", { class: `state state-${state}` }, state);
}

// ---- the force-position plot (a canvas; no library) ----

class CurvePlot {
  constructor(canvas) {
    this.canvas = canvas;
    this.points = [];
    this.xLabel = "stage position (mm)";
    this.yLabel = "force (N)";
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  setPoints(points) {
    this.points = points;
    this.canvas.dataset.points = String(points.length);
    this.draw();
  }

  // About `count` round tick values covering [lo, hi].
  static ticks(lo, hi, count) {
    const span = hi - lo || 1;
    const raw = span / count;
    const power = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 5, 10].map((m) => m * power).find((s) => s >= raw);
    const out = [];
    for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) out.push(+t.toFixed(10));
    return out;
  }

  // Tick labels with as many decimals as their step needs ("0.2", not "0.2000").
  static tickLabels(ticks) {
    const step = ticks.length > 1 ? ticks[1] - ticks[0] : 1;
    const decimals = Math.min(10, Math.max(0, -Math.floor(Math.log10(step) + 1e-9)));
    return ticks.map((t) => (Object.is(t, -0) ? 0 : t).toFixed(decimals));
  }

  draw() {
    const canvas = this.canvas;
    const ratio = window.devicePixelRatio || 1;
    const width = canvas.clientWidth, height = canvas.clientHeight;
    if (!width || !height) return;
    canvas.width = Math.round(width * ratio);
    canvas.height = Math.round(height * ratio);
    const g = canvas.getContext("2d");
    g.setTransform(ratio, 0, 0, ratio, 0, 0);
    g.clearRect(0, 0, width, height);
    const right = 16, top = 12, bottom = 42;
    g.font = "12px system-ui, sans-serif";

    let xs = this.points.map((p) => p[0]), ys = this.points.map((p) => p[1]);
    let x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(0, ...ys), y1 = Math.max(0, ...ys);
    if (!this.points.length) [x0, x1, y0, y1] = [0, 1, 0, 1];
    if (x1 - x0 < 1e-6) [x0, x1] = [x0 - 0.5, x1 + 0.5];
    if (y1 - y0 < 1e-6) [y0, y1] = [y0 - 0.5, y1 + 0.5];
    const pad = (y1 - y0) * 0.05;
    y0 -= pad;
    y1 += pad;
    // The y axis's title left of its widest tick label (6 px from the axis), never over it.
    const yTicks = CurvePlot.ticks(y0, y1, 6), yLabels = CurvePlot.tickLabels(yTicks);
    const tickWidth = Math.max(0, ...yLabels.map((l) => g.measureText(l).width));
    const left = Math.max(58, Math.ceil(6 + tickWidth + 10 + 16));
    const titleX = left - 6 - tickWidth - 10;  // the rotated title's baseline; its glyphs reach ~12 px left
    const w = width - left - right, h = height - top - bottom;
    const px = (x) => left + ((x - x0) / (x1 - x0)) * w;
    const py = (y) => top + h - ((y - y0) / (y1 - y0)) * h;

    g.fillStyle = "#5b6470";
    g.strokeStyle = "#e3e7ec";
    g.lineWidth = 1;
    g.textAlign = "center";
    g.textBaseline = "top";
    const xTicks = CurvePlot.ticks(x0, x1, 8), xLabels = CurvePlot.tickLabels(xTicks);
    xTicks.forEach((t, i) => {
      g.beginPath();
      g.moveTo(px(t), top);
      g.lineTo(px(t), top + h);
      g.stroke();
      g.fillText(xLabels[i], px(t), top + h + 6);
    });
    g.textAlign = "right";
    g.textBaseline = "middle";
    yTicks.forEach((t, i) => {
      g.beginPath();
      g.moveTo(left, py(t));
      g.lineTo(left + w, py(t));
      g.stroke();
      g.fillText(yLabels[i], left - 6, py(t));
    });
    g.strokeStyle = "#9aa3ad";
    g.strokeRect(left, top, w, h);
    g.textAlign = "center";
    g.textBaseline = "alphabetic";
    g.fillText(this.xLabel, left + w / 2, height - 6);
    g.save();
    // Where the title's glyphs end and the tick labels begin, for the dashboard test.
    canvas.dataset.yTitleRight = String(titleX + g.measureText(this.yLabel).actualBoundingBoxDescent);
    canvas.dataset.yTicksLeft = String(left - 6 - tickWidth);
    g.translate(titleX, top + h / 2);
    g.rotate(-Math.PI / 2);
    g.fillText(this.yLabel, 0, 0);
    g.restore();

    if (!this.points.length) {
      g.fillText("waiting for samples", left + w / 2, top + h / 2);
      return;
    }
    g.save();
    g.beginPath();
    g.rect(left, top, w, h);
    g.clip();
    g.strokeStyle = "#1f6feb";
    g.lineWidth = 1.5;
    g.beginPath();
    this.points.forEach(([x, y], i) => (i ? g.lineTo(px(x), py(y)) : g.moveTo(px(x), py(y))));
    g.stroke();
    const [lx, ly] = this.points[this.points.length - 1];
    g.fillStyle = "#d1242f";
    g.beginPath();
    g.arc(px(lx), py(ly), 3.5, 0, 2 * Math.PI);
    g.fill();
    g.restore();
  }
}

// ---- the dashboard ----

const live = { run: null, after: -1, points: [], cycling: false, following: false };
let plot = null;

function renderHeader(s) {
  $("bench-name").textContent =
    `${s.bench} · ${s.simulated_bench ? "simulated lab" : "lab instruments"} · ${s.time} time`;
}

function renderStatus(s) {
  renderHeader(s);
  fillFacts($("bench-facts"), [
    ["run", s.active_run ? `#${s.active_run} running` : "none running"],
    ["queued", String(s.queued)],
    ["database", s.database],
    ["force", s.live ? `${number(s.live.force_n)} N${s.live.overload ? " (overload)" : ""}` : "no reading"],
    ["position", s.live ? `${number(s.live.position_mm)} mm${s.live.moving ? ", moving" : ""}` : ""],
    ["storage", s.storage.fault ? `fault: ${s.storage.fault}` : `${s.storage.samples_written} samples written`],
  ]);
  fillTable($("devices"), s.devices.map((d) => [
    d.role,
    d.driver,
    stateBadge(d.state),
    d.force_n !== undefined ? `${number(d.force_n)} N` : d.position_mm !== undefined ? `${number(d.position_mm)} mm` : "",
  ]));

  const latched = s.estop.latched;
  document.body.dataset.estop = latched ? "latched" : "clear";
  $("estop-latched").hidden = !latched;
  $("estop-reason").textContent = latched ? s.estop.reason : "";
  $("estop").classList.toggle("is-latched", latched);

  if (s.active_run && s.active_run !== live.run) followRun(s.active_run);
}

function renderRuns(runs) {
  const queued = runs.filter((r) => r.state === "queued").reverse();
  fillTable($("queue"), queued.map((r) => [runLink(r.id), r.method, r.label]));
  $("queue-empty").hidden = queued.length > 0;
  fillTable($("runs"), runs.filter((r) => r.state !== "queued").map((r) => [
    runLink(r.id), r.method, r.label, stateBadge(r.state), timestamp(r.created_at), timestamp(r.ended_at),
  ]));
  if (!live.run && !live.following) {
    const latest = runs.find((r) => r.state !== "queued");
    if (latest) showFinishedRun(latest.id);
  }
}

function renderProgress(r) {
  const active = $("active");
  active.dataset.state = r.state || "";
  let fraction = r.progress || 0, text = "";
  if (r.cycle) {
    const c = r.cycle;
    const done = Math.max(0, c.done);
    fraction = c.total ? done / c.total : fraction;
    text = `cycle ${done} of ${c.total}`;
    if (c.cycles_per_s) text += ` · ${number(c.cycles_per_s, 3)} cycles/s`;
    if (c.eta_s !== null && c.eta_s !== undefined && r.state === "running") text += ` · ${duration(c.eta_s)} left`;
  } else if (r.steps) {
    text = `step ${Math.min(r.step + 1, r.steps)} of ${r.steps}`;
  }
  if (r.state && r.state !== "running") {
    text = `${r.state}${text ? " · " + text : ""}`;
    if (r.state === "completed") fraction = 1;
  }
  $("progress-fill").style.width = `${Math.round(fraction * 1000) / 10}%`;
  $("progress-text").textContent = text;
}

// The browser keeps a bounded curve: a cycling run keeps its newest points, any other run halves its density.
function addPoints(samples) {
  for (const s of samples) live.points.push([s[2], s[3]]);
  if (live.points.length > kMaxPlotPoints) {
    live.points = live.cycling ? live.points.slice(-kMaxPlotPoints * 3 / 4) : live.points.filter((_, i) => i % 2 === 0);
  }
}

async function followRun(id) {
  live.run = id;
  live.after = -1;
  live.points = [];
  live.following = true;
  const active = $("active");
  active.dataset.run = String(id);
  $("active-title").replaceChildren("run ", runLink(id));
  plot.setPoints([]);
  while (live.run === id) {
    let r;
    try {
      r = await api(`/dashboard/live/${id}?after=${live.after}&max_points=400&wait_ms=1000`);
    } catch (e) {
      await sleep(1000);
      continue;
    }
    if (live.run !== id) return;
    if (!r.active) {
      renderProgress({ state: r.state });
      break;
    }
    live.cycling = !!r.cycle;
    addPoints(r.samples);
    live.after = r.next_after;
    plot.setPoints(live.points);
    renderProgress(r);
    if (r.state !== "running" && r.samples.length === 0) break;
  }
  if (live.run === id) live.following = false;
}

// With nothing running, the live card shows the newest run's stored curve.
async function showFinishedRun(id) {
  if (live.shown === id) return;
  live.shown = id;
  try {
    const r = await api(`/dashboard/curve/${id}?max_points=1200`);
    if (live.run || live.following) return;
    $("active-title").replaceChildren("last run ", runLink(id));
    $("active").dataset.run = String(id);
    renderProgress({ state: r.state });
    plot.setPoints(r.samples.map((s) => [s[2], s[3]]));
  } catch (e) {
    /* the next refresh tries again */
  }
}

// The status line in the header, and with `render` the rest of the page from GET /status.
async function refreshStatus(render = renderStatus) {
  try {
    render(await api("/status"));
    $("connection").textContent = "connected";
    $("connection").className = "pill ok";
  } catch (e) {
    $("connection").textContent = e.status === 401 ? "session ended" : "daemon unreachable";
    $("connection").className = "pill bad";
    if (e.status === 401) showMessage("The session is no longer valid: run `metabench dashboard` for a new link.");
  }
}

async function refreshRuns() {
  try {
    renderRuns(await api("/runs?limit=20"));
  } catch (e) {
    /* shown by the status line */
  }
}

// The lab's benches and what each runs (GET /lab/benches; the daemon reads the lab database for it). The
// card stays hidden on a bench without [lab].
function renderLab(lab) {
  const card = $("lab-card");
  card.hidden = !lab.configured;
  if (!lab.configured) return;
  card.dataset.reachable = String(lab.reachable);
  if (!lab.reachable) {
    $("lab-note").textContent = "lab unreachable";
    $("lab-note").className = "bad-text";
    $("lab-note").title = lab.error || "";
    return;
  }
  $("lab-note").textContent = `${lab.benches.length} benches`;
  $("lab-note").className = "muted";
  $("lab-note").title = "";
  const rows = [];
  for (const b of lab.benches) {
    const last = timestamp(b.last_seen);
    if (!b.runs.length) rows.push([b.bench, b.name, "idle", "", "", "", "", "", last]);
    for (const r of b.runs)
      rows.push([b.bench, b.name, `#${r.local_id}`, r.method, stateBadge(r.state), r.label, r.batch,
                 timestamp(r.started_at), last]);
  }
  fillTable($("lab-benches"), rows);
}

async function refreshLab() {
  try {
    renderLab(await api("/lab/benches"));
  } catch (e) {
    /* the daemon itself is unreachable: shown by the status line */
  }
}

async function every(ms, task) {
  for (;;) {
    await task();
    await sleep(ms);
  }
}

function startHome() {
  $("home").hidden = false;
  plot = new CurvePlot($("live-plot"));
  $("estop").addEventListener("click", async () => {
    try {
      await api("/estop", { method: "POST", body: { reason: "emergency stop from the dashboard" } });
      showMessage("");
    } catch (e) {
      showMessage(`E-stop: ${e.message}`);
    }
    refreshStatus();
  });
  $("estop-reset").addEventListener("click", async () => {
    try {
      await api("/estop/reset", { method: "POST" });
      showMessage("");
    } catch (e) {
      showMessage(`Reset refused: ${e.message}`);
    }
    refreshStatus();
  });
  every(kStatusEveryMs, refreshStatus);
  every(kRunsEveryMs, refreshRuns);
  every(kLabEveryMs, refreshLab);
}

// ---- a run's page ----

async function startRunPage(id) {
  $("run-page").hidden = false;
  every(kStatusEveryMs, () => refreshStatus(renderHeader));
  let run;
  try {
    run = await api(`/runs/${id}`);
  } catch (e) {
    $("run-title").textContent = `Run ${id}`;
    showMessage(e.message);
    return;
  }
  document.title = `metabench: run ${id}`;
  $("run-title").replaceChildren(`Run ${id} · ${run.method} `, stateBadge(run.state));
  const facts = [
    ["specimen", String(run.specimen)],
    ["created", timestamp(run.created_at)],
    ["started", timestamp(run.started_at)],
    ["ended", timestamp(run.ended_at)],
    ["samples", String(run.sample_count)],
    ["source", run.source],
  ];
  if (run.stop_reason) facts.push(["stop reason", run.stop_reason]);
  if (run.cycles) facts.push(["cycles", `${run.cycles.last_completed ?? "none"} of ${run.cycles.total}`]);
  if (run.error) facts.push(["error", run.error]);
  fillFacts($("run-facts"), facts);

  const results = Object.entries(run.results || {});
  fillTable($("results"), results.map(([name, q]) => [
    name, number(q.measured), number(q.predicted), number(q.sim_truth),
    q.error_pct !== undefined && q.error_pct !== null ? `${number(q.error_pct, 3)} %` : "", q.unit || "",
  ]));
  $("results-empty").hidden = results.length > 0;
  fillTable($("events"), (run.events || []).map((e) => [number(e.t_s), e.kind, e.detail]));

  const res = await fetch(`/api/v1/runs/${id}/report.svg`, { credentials: "same-origin" });
  if (res.ok) {
    const img = $("report");
    img.src = URL.createObjectURL(await res.blob());
    img.hidden = false;
    $("report-note").textContent = "The picture `metabench report` draws, from the stored data.";
  } else {
    const reply = await res.json().catch(() => null);
    $("report-note").textContent = `No report picture: ${reply && reply.error ? reply.error.message : res.status}`;
  }
}

const runPath = window.location.pathname.match(/^\/runs\/(\d+)$/);
if (runPath) startRunPage(Number(runPath[1]));
else startHome();
