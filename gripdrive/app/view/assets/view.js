// The clinician's page: a WebSocket brings "now" (≤ 10 a second) and "history" (when it changed); controls
// are POSTs carrying the token. Everything here ships with gripdrive: nothing is loaded from elsewhere.
"use strict";
const TOKEN = document.querySelector('meta[name="gripdrive-token"]').content;
const MODE = document.querySelector('meta[name="gripdrive-mode"]').content;
const $ = (id) => document.getElementById(id);
// Only what changed is written: an unchanged value costs the browser no layout or paint (the page runs beside
// the 10 Hz loop, often on the same small machine).
const text = (id, v) => {
  const s = v === null || v === undefined ? "-" : String(v);
  const e = $(id);
  if (e.textContent !== s) e.textContent = s;
};
const TABLE_ROWS = 60;  // the newest episodes on the page; the report has more
let grips = 0;
let contextsShown = "";
window.gripdrive = { updates: 0, history: null, now: null };  // for tests and the curious

if (MODE === "replay") document.body.classList.add("replay");
$("export").href = "/report?token=" + encodeURIComponent(TOKEN);

function connect() {
  const ws = new WebSocket(`ws://${location.host}/ws?token=${encodeURIComponent(TOKEN)}`);
  ws.onopen = () => { $("link").textContent = "live"; $("link").classList.add("ok"); };
  ws.onclose = () => {
    $("link").textContent = "offline"; $("link").classList.remove("ok");
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => {
    const update = JSON.parse(ev.data);
    window.gripdrive.updates += 1;
    if (update.history) showHistory(update.history);
    if (update.now) showNow(update.now);
  };
}

function showNow(n) {
  window.gripdrive.now = n;
  text("hand-episode", n.episode === null || n.episode === undefined ? null : n.episode + 1);
  text("hand-tick", n.tick);
  text("hand-position", n.phase ? `${n.position} (${n.phase})` : n.position);
  text("hand-grip", n.grip === null || n.grip === undefined ? "none" : "grip " + (n.grip + 1));
  text("hand-command", n.action || n.command);
  if (n.device) {
    text("device-state", n.device.lifecycle);
    text("device-faults", n.device.faults.length ? n.device.faults.join(", ") : "none");
    text("heartbeat", n.device.heartbeat_age_s === null ? "no heartbeat (simulated hand)"
                                                        : (1000 * n.device.heartbeat_age_s).toFixed(0) + " ms");
  }
  text("gesture", n.gesture);
  text("roll", n.roll_deg === null || n.roll_deg === undefined ? null : n.roll_deg + "°");
  if (n.thresholds) {
    text("thresholds", `up ${n.thresholds.up[0]}…${n.thresholds.up[1]}°, down ${n.thresholds.down[0]}…` +
                       `${n.thresholds.down[1]}°`);
  }
  text("presses-total", n.presses_total);
  if (n.last_press) {
    text("last-press", `episode ${n.last_press.episode + 1}, tick ${n.last_press.tick}`);
    $("last-press").classList.add("press");
  }
  if (n.sensor) text("sensor", `out ${n.sensor.outage_s} s, ${n.sensor.disconnects} disconnects`);
  text("learning-state", n.learning === null ? "replay" : (n.learning ? "on" : "paused (greedy)"));
}

function showHistory(h) {
  window.gripdrive.history = h;
  grips = h.grips;
  const r = h.run || {};
  text("run-info", `${r.run_id || ""} · ${r.agent || ""} features · ${r.device || ""} device · ` +
                   `${r.sensor || ""} sensor`);
  text("completion", h.completion_rate === null ? null : Math.round(100 * h.completion_rate) + " %");
  text("episodes-to-learn", h.episodes_to_learn || "not yet");
  text("episodes-done", h.episodes_done);
  plot($("plot-presses"), h.presses_per_episode, "presses per episode");
  plot($("plot-steps"), h.steps_per_episode, "steps per episode");
  showBeliefs(h.beliefs);
  const body = $("episodes").tBodies[0];
  body.replaceChildren(...h.episodes.slice(-TABLE_ROWS).reverse().map((e) => row([
    e.episode + 1, e.object + 1, e.final_grip === null ? "-" : e.final_grip + 1,
    e.preferred_grip === null ? "?" : e.preferred_grip + 1, e.presses, e.steps, e.outcome])));
}

function row(cells, tag = "td") {
  const tr = document.createElement("tr");
  for (const c of cells) {
    const td = document.createElement(tag);
    td.textContent = String(c);
    tr.appendChild(td);
  }
  return tr;
}

function showBeliefs(b) {
  const table = $("beliefs");
  if (!b) {
    table.tHead.replaceChildren(row(["the learner's values are not in this log"], "th"));
    table.tBodies[0].replaceChildren();
    return;
  }
  text("epsilon", b.epsilon);
  text("steps", b.steps);
  const head = ["context"];
  for (let g = 0; g < grips; g++) head.push("grip " + (g + 1));
  head.push("prefer");
  const names = b.contexts.map((c) => c.context).join("|");
  if (names !== contextsShown) {  // rebuild the rows (and their grip choosers) only when contexts change
    contextsShown = names;
    table.tHead.replaceChildren(row(head, "th"));
    table.tBodies[0].replaceChildren(...b.contexts.map((c, i) => beliefRow(c, i)));
  }
  const all = b.contexts.flatMap((c) => c.q);
  const lo = Math.min(...all), hi = Math.max(...all);
  b.contexts.forEach((c, i) => {
    const tr = table.tBodies[0].rows[i];
    c.q.forEach((q, g) => {
      const td = tr.cells[g + 1];
      if (td.textContent !== q.toFixed(3)) td.textContent = q.toFixed(3);
      const f = hi > lo ? (q - lo) / (hi - lo) : 0.5;
      const colour = `hsl(${Math.round(10 + 110 * f)}, 70%, ${Math.round(88 - 25 * f)}%)`;
      if (td.dataset.colour !== colour) { td.style.background = colour; td.dataset.colour = colour; }
      td.classList.toggle("pick", c.pick === g);
    });
    tr.dataset.pick = c.pick === null ? "tie" : String(c.pick);
  });
}

function beliefRow(c, i) {
  const tr = document.createElement("tr");
  const th = document.createElement("th");
  th.textContent = c.context;
  tr.appendChild(th);
  c.q.forEach(() => tr.appendChild(document.createElement("td")));
  const td = document.createElement("td");
  const select = document.createElement("select");
  select.className = "prefer-grip";
  for (let g = 0; g < grips; g++) select.add(new Option("grip " + (g + 1), String(g)));
  const button = document.createElement("button");
  button.className = "prefer-set";
  button.textContent = "set";
  button.dataset.context = String(i);
  button.onclick = () => control({ action: "prefer", context: i, grip: Number(select.value) });
  td.append(select, button);
  tr.appendChild(td);
  return tr;
}

function plot(canvas, values, title) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, pad = 24;
  ctx.clearRect(0, 0, w, h);
  ctx.fillStyle = "#334"; ctx.font = "12px sans-serif";
  ctx.fillText(title + (values.length ? ` (last ${values[values.length - 1]})` : " (no episodes yet)"), pad, 14);
  if (!values.length) return;
  const top = Math.max(1, ...values);
  ctx.strokeStyle = "#ccd"; ctx.strokeRect(pad, 20, w - 2 * pad, h - 20 - pad);
  ctx.fillText(String(top), 2, 28); ctx.fillText("0", 8, h - pad);
  ctx.strokeStyle = "#1f5fa8"; ctx.lineWidth = 2; ctx.beginPath();
  values.forEach((v, i) => {
    const x = pad + (w - 2 * pad) * (values.length > 1 ? i / (values.length - 1) : 0.5);
    const y = h - pad - (h - 20 - pad) * (v / top);
    if (i === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
  });
  ctx.stroke();
  canvas.dataset.points = String(values.length);
}

async function control(body) {
  body.who = $("who").value;
  const res = await fetch("/api/control", {
    method: "POST", headers: { "Content-Type": "application/json", "X-Gripdrive-Token": TOKEN },
    body: JSON.stringify(body),
  });
  const answer = await res.json().catch(() => ({ ok: false, error: `HTTP ${res.status}` }));
  $("message").textContent = answer.ok ? `${body.action}: done` : answer.error;
  $("message").classList.toggle("ok", !!answer.ok);
  return answer;
}

$("pause").onclick = () => control({ action: "pause" });
$("resume").onclick = () => control({ action: "resume" });
$("reset").onclick = () => { if (confirm("Forget everything the hand has learned?")) control({ action: "reset" }); };
connect();
