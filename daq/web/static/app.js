// insd live page: the survey so far from the page's server-sent events (/api/live), the
// buttons through the JSON API. No library: canvas drawing and the DOM, nothing fetched
// from the internet. Units: metres and seconds; the plan is east to the right, north up.
"use strict";

// How long to stand still before moving on (docs/field.md): the alignment standstill,
// and a stay at a stop.
const ALIGN_HOLD_S = 10;
const STAY_HOLD_S = 5;
const NEAR_SPAN_M = 40;
const COLORS = {
  track: "#0b5cad", bad: "#b71c1c", grid: "#e3e6ea", axis: "#9aa1a9", text: "#3b4149",
  here: "#e65100", sigma: "rgba(255,152,0,0.25)", kp: "#6a3fb5", stop: "#222",
};
const PHASES = { align: "ALIGNING", moving: "MOVING", stopped: "STOPPED" };
// the events in the crew's words (daq.payloads EventMsg kinds and sources)
const KINDS = { "survey-start": "survey started", "survey-end": "survey closed", "known-point": "known point", "same-as": "loop closure",
  relevel: "re-level", device: "device", gap: "gap", overflow: "overflow", problem: "problem" };
const SOURCES = { din: "button", gpio: "button", software: "page or command" };

const S = {
  survey: "", points: [], stops: [], pos: null, status: null, setup: null, link: "waiting",
  view: "all", events: [], problemAt: 0,
};

const $ = (id) => document.getElementById(id);
const fmt = (v, nd = 2) => (v === null || v === undefined || !isFinite(v) ? "\u2013" : v.toFixed(nd));
const metres = (v, nd = 2) => (v === null || v === undefined ? "\u2013" : `${fmt(v, nd)} m`);

// ---------------------------------------------------------------------------- stream
let source = null;
function connect() {
  source = new EventSource("/api/live");
  source.addEventListener("snapshot", (e) => onSnapshot(JSON.parse(e.data)));
  source.addEventListener("track", (e) => onTrack(JSON.parse(e.data)));
  source.addEventListener("stops", (e) => { S.stops = JSON.parse(e.data); redraw(); });
  source.addEventListener("pos", (e) => { S.pos = JSON.parse(e.data); showPos(); redraw(); });
  source.addEventListener("status", (e) => { S.status = JSON.parse(e.data); showStatus(); });
  source.addEventListener("event", (e) => onEvent(JSON.parse(e.data), true));
  source.addEventListener("link", (e) => { S.link = JSON.parse(e.data).state; showLink(); });
  source.onopen = () => { S.link = S.link === "lost" ? "waiting" : S.link; showLink(); };
  source.onerror = () => { S.link = "lost"; showLink(); };
}

function onSnapshot(s) {
  const newSurvey = s.survey !== S.survey;
  Object.assign(S, { survey: s.survey, points: s.points, stops: s.stops, pos: s.pos,
    status: s.status, link: s.link, setup: s.setup });
  $("events").textContent = "";
  S.events = [];
  for (const ev of s.events) onEvent(ev, false);
  setupView();
  showPos(); showStatus(); showLink(); redraw();
  if (newSurvey) loadSurveys();
}

function onTrack(m) {
  if (m.survey !== S.survey) return;
  if (m.from_t !== null) {
    let i = S.points.length;
    while (i > 0 && S.points[i - 1][0] >= m.from_t - 1e-9) i--;
    S.points.length = i;
  }
  for (const p of m.points) S.points.push(p);
  redraw();
}

function onEvent(ev, live) {
  S.events.push(ev);
  const li = document.createElement("li");
  if (ev.problem) li.className = "problem";
  const when = new Date(ev.at * 1000).toLocaleTimeString([], { hour12: false });
  const src = SOURCES[ev.source];
  const what = (KINDS[ev.kind] || ev.kind) + (ev.accepted ? "" : " rejected") + (src ? ` (${src})` : "");
  li.innerHTML = `<span class="when"></span><span class="what"></span><span class="detail"></span>`;
  li.querySelector(".when").textContent = when;
  li.querySelector(".what").textContent = what;
  li.querySelector(".detail").textContent = ev.detail || (ev.t !== null ? `at ${fmt(ev.t, 1)} s` : "");
  li.dataset.kind = ev.kind;
  const list = $("events");
  list.insertBefore(li, list.firstChild);
  while (list.children.length > 100) list.removeChild(list.lastChild);
  if (live && ev.problem) showProblem(`${what}: ${ev.detail}`);
  if (live && (ev.kind === "survey-start" || ev.kind === "survey-end")) setTimeout(loadSurveys, 1500);
}

// ---------------------------------------------------------------------------- text
function setupView() {
  const s = S.setup || {};
  $("axes-note").textContent = s.true_north ? "true north up" : "magnetic north up";
  $("k-n").textContent = s.true_north ? "North (true)" : "North (magnetic)";
  $("k-e").textContent = s.true_north ? "East (true)" : "East (magnetic)";
  $("legend-kp").hidden = !(s.known_points && s.known_points.length);
  $("latlon-row").hidden = !s.origin;
  const kps = (s.known_points || []).length;
  $("btn-kp").innerHTML = `Known point<br><small>${kps ? `${kps} listed` : "none set"}</small>`;
  $("foot").textContent = `insd ${s.version || ""} \u00b7 strategy ${s.strategy || "?"} \u00b7 ` +
    `source ${s.source || "?"} \u00b7 ` + (s.true_north ? `declination ${fmt(s.declination, 1)}\u00b0 E \u00b7 ` : "") +
    `updates ${s.update_hz || "?"} a second`;
}

function showPos() {
  const p = S.pos;
  const bar = $("phasebar");
  if (!p) {
    bar.className = "phase-none";
    $("phase").textContent = S.survey ? "STARTING" : "WAITING";
    $("phase-hint").textContent = "for the first samples";
  } else {
    bar.className = `phase-${p.phase}`;
    const s = Math.floor(p.phase_s || 0);
    let hint = "";
    if (p.phase === "align") hint = s < ALIGN_HOLD_S ? "hold still" : "still: ready to GO";
    else if (p.phase === "stopped") hint = s < STAY_HOLD_S ? "hold still" : "ready to GO";
    else hint = `${fmt(p.speed, 1)} m/s`;
    $("phase").textContent = PHASES[p.phase] + (p.phase === "moving" ? "" : ` ${s} s`);
    $("phase-hint").textContent = (p.valid ? "" : "NOT VALID \u00b7 ") + hint;
    $("v-n").textContent = metres(p.n, 3);
    $("v-e").textContent = metres(p.e, 3);
    $("v-u").textContent = metres(p.u, 3);
    $("v-sh").textContent = p.sigma_h === null ? "\u2013" : `\u00b1${fmt(p.sigma_h, 3)} m`;
    $("v-sv").textContent = p.sigma_v === null ? "\u2013" : `\u00b1${fmt(p.sigma_v, 3)} m`;
    $("v-seg").textContent = String(p.segment);
    if (p.lat !== null && p.lat !== undefined) {
      const ns = p.lat >= 0 ? "N" : "S", ew = p.lon >= 0 ? "E" : "W";
      $("v-ll").textContent = `${Math.abs(p.lat).toFixed(7)}\u00b0 ${ns}  ${Math.abs(p.lon).toFixed(7)}\u00b0 ${ew}  h ${fmt(p.h, 2)} m`;
    }
  }
  const moving = p && p.phase === "moving";
  $("btn-stop").classList.toggle("primary", !!moving);
  $("btn-go").classList.toggle("primary", !!p && !moving);
  const rest = p && p.phase !== "moving";
  $("btn-relevel").disabled = !rest;
  const kp = S.setup && S.setup.takes_known_points && S.setup.known_points.length;
  $("btn-kp").disabled = !(kp && p && p.phase === "stopped");
}

function showStatus() {
  const s = S.status;
  if (!s) return;
  const rate = S.setup ? S.setup.rate_hz : 500;
  setVal("v-rate", `${fmt(s.sample_rate, 0)} Hz`, s.sample_rate < 0.95 * rate);
  setVal("v-dev", s.device, s.device !== "streaming");
  setVal("v-drops", String(s.drops), s.drops > 0);
  $("v-survey").textContent = s.survey + (s.recording ? " (recording)" : " (not recorded)");
  showGnss(s.gnss);
}

// one line: the fix, its age and sigma, the fixes used and dropped (status.gnss)
function showGnss(g) {
  $("gnss-row").hidden = !g;
  if (!g) return;
  let text;
  if (g.state !== "connected") text = `${g.source} ${g.state}`;
  else {
    text = { 1: "no fix", 2: "2-D", 3: "3-D" }[g.mode] || "no report";
    if (g.quality) text += ` ${g.quality}`;
    if (g.satellites >= 0) text += `, ${g.satellites} sat`;
    if (g.age !== null && g.age !== undefined) text += `, ${fmt(g.age, 1)} s old`;
    if (g.sigma_h !== null && g.sigma_h !== undefined) text += `, \u00b1${fmt(g.sigma_h, 3)} m`;
  }
  const dropped = (g.dropped_late || 0) + (g.dropped_ahead || 0) + (g.dropped_early || 0);
  text += ` \u00b7 used ${g.used || 0}/${g.fixes || 0}, dropped ${dropped}, gated ${g.gated || 0}`;
  setVal("v-gnss", text, g.lost || g.state !== "connected" || g.mode !== 3 && g.mode !== 2);
}

function setVal(id, text, bad) {
  const el = $(id);
  el.textContent = text;
  el.classList.toggle("bad", !!bad);
}

function showLink() {
  const b = $("link-banner");
  if (S.link === "silent") { b.hidden = false; b.textContent = "No data from the daemon: is insd running?"; }
  else if (S.link === "lost") { b.hidden = false; b.textContent = "No connection to the trailer: reconnecting\u2026"; }
  else b.hidden = true;
}

function showProblem(text) {
  $("problem-text").textContent = text;
  $("problem-banner").hidden = false;
  S.problemAt = Date.now();
}
$("problem-close").onclick = () => { $("problem-banner").hidden = true; };
setInterval(() => { if (S.problemAt && Date.now() - S.problemAt > 60000) $("problem-banner").hidden = true; }, 5000);

let toastTimer = 0;
function toast(text, ok) {
  const t = $("toast");
  t.textContent = text;
  t.className = ok ? "ok" : "bad";
  t.hidden = false;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => { t.hidden = true; }, ok ? 2500 : 6000);
}

// ---------------------------------------------------------------------------- buttons
async function api(path, body) {
  try {
    const r = await fetch(path, { method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify(body || {}) });
    const reply = await r.json();
    return reply;
  } catch (e) {
    return { ok: false, error: `no answer from the trailer (${e.message || e})` };
  }
}

function press(btn, fn) {
  btn.addEventListener("click", async () => {
    if (btn.dataset.busy) return;
    btn.dataset.busy = "1";
    if (navigator.vibrate) navigator.vibrate(40);
    try { await fn(); } finally { setTimeout(() => { delete btn.dataset.busy; }, 600); }
  });
}

async function mark(kind) {
  const r = await api("/api/mark", { kind });
  const name = kind === "stop" ? "Stop" : "Go";
  if (!r.ok) toast(`${name}: ${r.error}`, false);
  else if (!r.accepted) toast(`${name} rejected: ${r.reason || "see Events"}`, false);
  else toast(`${name} at ${fmt(r.t, 1)} s`, true);
}
press($("btn-stop"), () => mark("stop"));
press($("btn-go"), () => mark("go"));

press($("btn-kp"), async () => {
  const list = $("kp-list");
  list.textContent = "";
  for (const p of (S.setup && S.setup.known_points) || []) {
    const li = document.createElement("li");
    const b = document.createElement("button");
    b.type = "button";
    b.innerHTML = "<b></b><span></span>";
    b.querySelector("b").textContent = p.name;
    // on the plan's axes, as the numbers above (true north with an origin)
    b.querySelector("span").textContent = `north ${fmt(p.n, 2)}  east ${fmt(p.e, 2)}  up ${fmt(p.u, 2)} m  (1\u03c3 ${fmt(p.sigma, 3)} m)`;
    b.onclick = async () => {
      $("kp-dialog").close();
      const r = await api("/api/known-point", { name: p.name });
      if (!r.ok) toast(`Known point ${p.name}: ${r.error}`, false);
      else toast(`${p.name}: ${r.detail}`, r.accepted);
    };
    li.appendChild(b);
    list.appendChild(li);
  }
  // loop closures: the earlier stops nearest to here (stopped, this stay is stop p.segment)
  const same = $("same-list");
  same.textContent = "";
  const p = S.pos;
  const near = S.stops.filter((s) => !(p && p.phase === "stopped" && s[0] >= p.segment))
    .map((s) => [s, p ? Math.hypot(s[2] - p.e, s[3] - p.n) : NaN])
    .sort((a, b) => a[1] - b[1]).slice(0, 6);
  if (!near.length) same.innerHTML = '<li class="muted">no earlier stop yet</li>';
  for (const [s, d] of near) {
    const li = document.createElement("li");
    const b = document.createElement("button");
    b.type = "button";
    b.innerHTML = "<b></b><span></span>";
    b.querySelector("b").textContent = `Stop ${s[0]}`;
    b.querySelector("span").textContent = `${Number.isFinite(d) ? `${fmt(d, 2)} m from here \u00b7 ` : ""}stopped at ${fmt(s[1], 0)} s`;
    b.onclick = async () => {
      $("kp-dialog").close();
      const r = await api("/api/same-as", { stop: s[0] });
      if (!r.ok) toast(`Same as stop ${s[0]}: ${r.error}`, false);
      else toast(r.detail, r.accepted);
    };
    li.appendChild(b);
    same.appendChild(li);
  }
  $("kp-dialog").showModal();
});

press($("btn-relevel"), async () => {
  const r = await api("/api/relevel");
  toast(r.ok ? `Re-level: ${r.detail}` : `Re-level: ${r.error}`, r.ok);
});
press($("btn-new"), async () => {
  if (!confirm("Close this survey and start a new one? (The trailer must then stand still to align.)")) return;
  const r = await api("/api/new-survey");
  toast(r.ok ? "A new survey starts now: hold still to align" : `New survey: ${r.error}`, r.ok);
});

for (const [id, view] of [["view-all", "all"], ["view-near", "near"]]) {
  $(id).onclick = () => {
    S.view = view;
    $("view-all").classList.toggle("on", view === "all");
    $("view-near").classList.toggle("on", view === "near");
    redraw();
  };
}

// ---------------------------------------------------------------------------- surveys
async function loadSurveys() {
  const ul = $("surveys");
  let r;
  try { r = await (await fetch("/api/surveys")).json(); } catch (e) { return; }
  ul.textContent = "";
  if (!r.directory) { ul.innerHTML = '<li class="muted">This daemon records nothing.</li>'; return; }
  if (!r.surveys.length) { ul.innerHTML = '<li class="muted">None yet.</li>'; return; }
  for (const s of r.surveys.slice(0, 30)) {
    const li = document.createElement("li");
    const start = s.started_utc ? new Date(s.started_utc * 1000) : null;
    const when = start ? `${start.toLocaleDateString()} ${start.toLocaleTimeString([], { hour12: false })}` : "";
    const dur = s.duration_s ? `${Math.round(s.duration_s / 60)} min` : "";
    const state = s.recording ? '<span class="live">recording now</span> (downloads what is recorded so far)'
      : s.complete ? "" : "not closed";
    li.innerHTML = `<div class="sid"></div><div class="meta"></div><div class="dl"></div>`;
    li.querySelector(".sid").textContent = s.id;
    li.querySelector(".meta").innerHTML = [when, dur, s.segments ? `${s.segments} stops` : "", state]
      .filter(Boolean).join(" \u00b7 ");
    if (s.refused || s.damaged) {  // file names and what a file holds: text, never HTML
      const p = document.createElement("div");
      p.className = "problem";
      p.textContent = s.refused ? `Not served: ${s.refused}` : `Damaged: ${s.damaged}`;
      li.insertBefore(p, li.querySelector(".dl"));
    }
    for (const [f, url] of Object.entries(s.exports)) {
      const a = document.createElement("a");
      a.href = url; a.textContent = f === "geojson" ? "GeoJSON" : f.toUpperCase();
      a.setAttribute("download", "");
      li.querySelector(".dl").appendChild(a);
    }
    ul.appendChild(li);
  }
}
$("surveys-refresh").onclick = loadSurveys;
setInterval(loadSurveys, 30000);

// ---------------------------------------------------------------------------- drawing
let pending = false;
function redraw() {
  if (pending) return;
  pending = true;
  requestAnimationFrame(() => { pending = false; drawPlan(); drawProfile(); });
}
window.addEventListener("resize", redraw);

function canvas2d(el) {
  const dpr = window.devicePixelRatio || 1;
  const w = el.clientWidth, h = el.clientHeight;
  if (el.width !== Math.round(w * dpr) || el.height !== Math.round(h * dpr)) {
    el.width = Math.round(w * dpr); el.height = Math.round(h * dpr);
  }
  const g = el.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  return [g, w, h];
}

function niceStep(span, target) {
  const raw = span / Math.max(1, target);
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}
const tick = (v, step) => (step < 1 ? v.toFixed(step < 0.1 ? 2 : 1) : String(Math.round(v)));

function drawPlan() {
  const el = $("plan");
  const [g, W, H] = canvas2d(el);
  const pts = S.points, p = S.pos;
  const kps = (S.setup && S.setup.known_points) || [];
  const L = 46, R = 10, T = 10, B = 40;
  // what to fit: the track, the stops, here, the start; known points close to the work
  let xs = [0], ys = [0];
  if (S.view === "near" && p) { xs = [p.e - NEAR_SPAN_M / 2, p.e + NEAR_SPAN_M / 2]; ys = [p.n - NEAR_SPAN_M / 2, p.n + NEAR_SPAN_M / 2]; }
  else {
    for (const q of pts) { xs.push(q[1]); ys.push(q[2]); }
    if (p) { xs.push(p.e); ys.push(p.n); }
  }
  let x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  if (S.view !== "near") {
    const reach = Math.max(50, x1 - x0, y1 - y0);
    for (const k of kps) {
      if (k.e > x0 - reach && k.e < x1 + reach && k.n > y0 - reach && k.n < y1 + reach) {
        x0 = Math.min(x0, k.e); x1 = Math.max(x1, k.e); y0 = Math.min(y0, k.n); y1 = Math.max(y1, k.n);
      }
    }
  }
  const pw = W - L - R, ph = H - T - B;
  let span = Math.max(x1 - x0, (y1 - y0) * pw / ph, 10) * 1.12;
  const scale = pw / span; // px per metre, the same on both axes
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  const X = (e) => L + pw / 2 + (e - cx) * scale;
  const Y = (n) => T + ph / 2 - (n - cy) * scale;
  // grid and labels
  const step = niceStep(pw / scale, pw > 500 ? 8 : 4);
  g.font = "13px system-ui, sans-serif";
  g.lineWidth = 1;
  const ex0 = cx - pw / 2 / scale, ex1 = cx + pw / 2 / scale;
  const ny0 = cy - ph / 2 / scale, ny1 = cy + ph / 2 / scale;
  g.fillStyle = COLORS.text; g.strokeStyle = COLORS.grid;
  g.textAlign = "center"; g.textBaseline = "top";
  for (let v = Math.ceil(ex0 / step) * step; v <= ex1; v += step) {
    const x = X(v);
    g.beginPath(); g.moveTo(x, T); g.lineTo(x, T + ph); g.stroke();
    g.fillText(tick(v, step), x, T + ph + 4);
  }
  g.textAlign = "right"; g.textBaseline = "middle";
  for (let v = Math.ceil(ny0 / step) * step; v <= ny1; v += step) {
    const y = Y(v);
    g.beginPath(); g.moveTo(L, y); g.lineTo(L + pw, y); g.stroke();
    g.fillText(tick(v, step), L - 5, y);
  }
  g.strokeStyle = COLORS.axis; g.strokeRect(L, T, pw, ph);
  g.font = "600 13px system-ui, sans-serif"; g.fillStyle = COLORS.text;
  g.textAlign = "center"; g.textBaseline = "bottom";
  g.fillText("east, m", L + pw / 2, H - 2);
  g.save(); g.translate(12, T + ph / 2); g.rotate(-Math.PI / 2); g.textBaseline = "middle";
  g.fillText("north, m", 0, 0); g.restore();
  g.save();
  g.beginPath(); g.rect(L, T, pw, ph); g.clip();
  // the track, valid stretches solid, the rest dashed red
  g.lineJoin = "round"; g.lineCap = "round";
  let drawn = 0;
  for (let i = 1; i < pts.length; i++) {
    const a = pts[i - 1], b = pts[i];
    const ok = a[4] && b[4];
    g.strokeStyle = ok ? COLORS.track : COLORS.bad;
    g.lineWidth = ok ? 3 : 2.5;
    g.setLineDash(ok ? [] : [6, 5]);
    g.beginPath(); g.moveTo(X(a[1]), Y(a[2])); g.lineTo(X(b[1]), Y(b[2])); g.stroke();
    drawn++;
  }
  g.setLineDash([]);
  $("legend-bad").hidden = !pts.some((q) => !q[4]);
  // the start, the stops, the known points
  g.fillStyle = "#222"; g.fillRect(X(0) - 5, Y(0) - 5, 10, 10);
  for (const s of S.stops) {
    g.beginPath(); g.arc(X(s[2]), Y(s[3]), 4.5, 0, 2 * Math.PI);
    g.fillStyle = "#fff"; g.fill(); g.lineWidth = 2.5; g.strokeStyle = COLORS.stop; g.stroke();
  }
  g.font = "600 13px system-ui, sans-serif"; g.textAlign = "left"; g.textBaseline = "bottom";
  for (const k of kps) {
    const x = X(k.e), y = Y(k.n);
    g.beginPath(); g.moveTo(x, y - 9); g.lineTo(x - 7, y + 5); g.lineTo(x + 7, y + 5); g.closePath();
    g.fillStyle = COLORS.kp; g.fill();
    g.fillText(k.name, x + 8, y - 2);
  }
  // here, with its 1-sigma circle and its heading
  if (p) {
    const x = X(p.e), y = Y(p.n);
    if (p.sigma_h) {
      g.beginPath(); g.arc(x, y, Math.max(p.sigma_h * scale, 0), 0, 2 * Math.PI);
      g.fillStyle = COLORS.sigma; g.fill(); g.lineWidth = 1.5; g.strokeStyle = COLORS.here; g.stroke();
    }
    if (p.heading !== null) {
      const hd = ((p.heading + (S.setup && S.setup.true_north ? S.setup.declination : 0)) * Math.PI) / 180;
      g.beginPath(); g.moveTo(x, y); g.lineTo(x + 20 * Math.sin(hd), y - 20 * Math.cos(hd));
      g.lineWidth = 3; g.strokeStyle = COLORS.here; g.stroke();
    }
    g.beginPath(); g.arc(x, y, 7, 0, 2 * Math.PI);
    g.fillStyle = COLORS.here; g.fill(); g.lineWidth = 2; g.strokeStyle = "#fff"; g.stroke();
    if (p.sigma_h !== null && p.sigma_h !== undefined) {
      // the circle is to scale, often smaller than the dot: its radius said beside it
      const label = `1\u03c3 ${fmt(p.sigma_h, p.sigma_h < 0.1 ? 3 : 2)} m`;
      g.font = "700 13px system-ui, sans-serif"; g.textBaseline = "middle";
      const tw = g.measureText(label).width;
      const left = x + 12 + tw > L + pw;
      const tx = left ? x - 12 - tw : x + 12;
      g.fillStyle = "rgba(255,255,255,0.85)"; g.fillRect(tx - 3, y - 9, tw + 6, 18);
      g.fillStyle = COLORS.here; g.textAlign = "left"; g.fillText(label, tx, y);
    }
  }
  g.restore();
  // the north arrow (the grid's labels give the scale: a bar would hide the track)
  const ax = L + pw - 22, ay = T + 12;
  g.fillStyle = COLORS.text;
  g.beginPath(); g.moveTo(ax, ay); g.lineTo(ax - 7, ay + 18); g.lineTo(ax, ay + 13); g.lineTo(ax + 7, ay + 18); g.closePath(); g.fill();
  g.font = "700 14px system-ui, sans-serif"; g.textAlign = "center"; g.textBaseline = "top";
  g.fillText("N", ax, ay + 20);
  el.dataset.points = String(pts.length);
  el.dataset.segments = String(drawn);
}

function drawProfile() {
  const el = $("profile");
  const [g, W, H] = canvas2d(el);
  const pts = S.points;
  const L = 46, R = 10, T = 8, B = 40;
  const pw = W - L - R, ph = H - T - B;
  const d = new Float64Array(pts.length);
  for (let i = 1; i < pts.length; i++) d[i] = d[i - 1] + Math.hypot(pts[i][1] - pts[i - 1][1], pts[i][2] - pts[i - 1][2]);
  const total = pts.length ? d[pts.length - 1] : 0;
  $("v-d").textContent = metres(total, 1);
  let u0 = 0, u1 = 0;
  for (const q of pts) { u0 = Math.min(u0, q[3]); u1 = Math.max(u1, q[3]); }
  if (S.pos) { u0 = Math.min(u0, S.pos.u); u1 = Math.max(u1, S.pos.u); }
  const um = (u0 + u1) / 2, us = Math.max(u1 - u0, 1) * 1.15;
  const dmax = Math.max(total, 10) * 1.02;
  const X = (v) => L + (v / dmax) * pw;
  const Y = (u) => T + ph / 2 - ((u - um) / us) * ph;
  g.font = "13px system-ui, sans-serif"; g.lineWidth = 1; g.strokeStyle = COLORS.grid; g.fillStyle = COLORS.text;
  const sx = niceStep(dmax, pw > 500 ? 8 : 4);
  g.textAlign = "center"; g.textBaseline = "top";
  for (let v = 0; v <= dmax; v += sx) {
    g.beginPath(); g.moveTo(X(v), T); g.lineTo(X(v), T + ph); g.stroke();
    g.fillText(tick(v, sx), X(v), T + ph + 4);
  }
  const sy = niceStep(us, 3);
  g.textAlign = "right"; g.textBaseline = "middle";
  for (let v = Math.ceil((um - us / 2) / sy) * sy; v <= um + us / 2; v += sy) {
    g.beginPath(); g.moveTo(L, Y(v)); g.lineTo(L + pw, Y(v)); g.stroke();
    g.fillText(tick(v, sy), L - 5, Y(v));
  }
  g.strokeStyle = COLORS.axis; g.strokeRect(L, T, pw, ph);
  g.font = "600 13px system-ui, sans-serif"; g.textAlign = "center"; g.textBaseline = "bottom";
  g.fillText("distance along the track, m", L + pw / 2, H - 2);
  g.save(); g.translate(12, T + ph / 2); g.rotate(-Math.PI / 2); g.textBaseline = "middle";
  g.fillText("up, m", 0, 0); g.restore();
  g.save(); g.beginPath(); g.rect(L, T, pw, ph); g.clip();
  g.lineWidth = 3; g.lineJoin = "round"; g.strokeStyle = COLORS.track;
  g.beginPath();
  for (let i = 0; i < pts.length; i++) { const x = X(d[i]), y = Y(pts[i][3]); if (i) g.lineTo(x, y); else g.moveTo(x, y); }
  g.stroke();
  if (S.pos && pts.length) {
    g.beginPath(); g.arc(X(total), Y(S.pos.u), 6, 0, 2 * Math.PI);
    g.fillStyle = COLORS.here; g.fill(); g.lineWidth = 2; g.strokeStyle = "#fff"; g.stroke();
  }
  g.restore();
}

connect();
loadSurveys();
