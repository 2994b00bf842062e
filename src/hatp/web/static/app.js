// The hatp dashboard: a model folded from the event stream, drawn as SVG, no libraries.
"use strict";

const SVG_NS = "http://www.w3.org/2000/svg";
const LANES = ["human", "robot"];
const token = new URLSearchParams(location.search).get("token");
let events = [];
let live = false;
let shown = null; // null: every event; a number: the replay's position
let pending = false;

function agentsOf(mode) {
  return mode === "both" ? LANES : LANES.filter((a) => a === mode);
}

function fold(list) {
  const m = { time: 0, planned: {}, executed: [], open: {}, lanes: {}, state: [], plans: [],
              done: new Set(), outcome: null, paused: false };
  for (const e of list) {
    m.time = Math.max(m.time, e.time);
    const d = e.data || {};
    switch (e.kind) {
      case "plan": {
        m.plans.push({ time: e.time, reason: d.reason, ms: d.planning_ms, status: d.status });
        const now = new Set();
        for (const [task, mode, start, end] of d.tasks) {
          m.planned[task] = { mode, start, end };
          now.add(task);
        }
        for (const task of Object.keys(m.planned)) {
          if (!now.has(task) && !m.done.has(task) && !(task in m.open)) delete m.planned[task];
        }
        break;
      }
      case "dispatch":
        m.open[e.task] = { task: e.task, mode: d.mode, start: e.time };
        for (const a of agentsOf(d.mode)) m.lanes[a] = e.task;
        break;
      case "task-done":
      case "interrupted":
      case "task-failed": {
        const run = m.open[e.task];
        if (run) {
          m.executed.push({ ...run, end: e.time, outcome: e.kind });
          delete m.open[e.task];
          for (const a of agentsOf(run.mode)) if (m.lanes[a] === e.task) delete m.lanes[a];
        }
        if (e.kind === "task-done") m.done.add(e.task);
        break;
      }
      case "step":
      case "sensor":
        if (d.state) m.state = d.state;
        break;
      case "stop": m.paused = true; break;
      case "resume": m.paused = false; break;
      case "goal": m.outcome = { ok: true, text: "goal reached" }; break;
      case "safe-stop": m.outcome = { ok: false, text: "safe stop: " + d.reason }; break;
    }
  }
  return m;
}

function el(tag, attrs, text) {
  const node = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

function niceStep(span) {
  const raw = span / 10;
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  return [1, 2, 5, 10].map((k) => k * p).find((s) => s >= raw);
}

function drawGantt(m) {
  const svg = document.getElementById("gantt");
  const width = svg.clientWidth || 1200;
  svg.setAttribute("viewBox", `0 0 ${width} 180`);
  svg.replaceChildren();
  const left = 120, right = 15, top = 20, rowH = 24, gap = 18;
  const bars = Object.entries(m.planned).map(([task, p]) => p.end);
  const tmax = Math.max(10, m.time, ...bars) * 1.03;
  const x = (t) => left + (t / tmax) * (width - left - right);
  const step = niceStep(tmax);
  for (let t = 0; t <= tmax; t += step) {
    svg.append(el("line", { x1: x(t), x2: x(t), y1: top - 5, y2: 160, stroke: "#eee" }));
    svg.append(el("text", { x: x(t), y: 174, class: "axis", "text-anchor": "middle" }, `${t}s`));
  }
  const rows = {};
  LANES.forEach((lane, k) => {
    const y0 = top + k * (2 * rowH + gap);
    rows[lane] = { planned: y0, executed: y0 + rowH };
    svg.append(el("text", { x: 5, y: y0 + 16, class: "lane-label" }, `${lane} · planned`));
    svg.append(el("text", { x: 5, y: y0 + rowH + 16, class: "lane-label" }, `${lane} · executed`));
  });
  const bar = (task, mode, start, end, kind, extra) => {
    for (const lane of agentsOf(mode)) {
      const y = rows[lane][kind] + 2;
      const w = Math.max(1, x(end) - x(start));
      const r = el("rect", { x: x(start), y, width: w, height: rowH - 4,
                              class: `${kind} ${mode} ${extra || ""}`, "data-task": task });
      r.append(el("title", {}, `${task} (${mode}) ${start.toFixed(1)}–${end.toFixed(1)} s`));
      svg.append(r);
      if (w > task.length * 5) {
        svg.append(el("text", { x: x(start) + 2, y: y + 13, class: "bar-label" }, task));
      }
    }
  };
  for (const [task, p] of Object.entries(m.planned)) bar(task, p.mode, p.start, p.end, "planned");
  for (const s of m.executed) {
    bar(s.task, s.mode, s.start, s.end, "executed", s.outcome === "task-done" ? "" : "failed");
  }
  for (const s of Object.values(m.open)) bar(s.task, s.mode, s.start, m.time, "executed", "running");
  svg.append(el("line", { x1: x(m.time), x2: x(m.time), y1: top - 8, y2: 160, class: "now" }));
}

function render() {
  pending = false;
  const list = shown === null ? events : events.slice(0, shown);
  const m = fold(list);
  document.getElementById("clock").textContent = `t = ${m.time.toFixed(1)} s`;
  const out = document.getElementById("outcome");
  out.textContent = m.outcome ? m.outcome.text : m.paused ? "robot lane stopped" : "";
  out.className = m.outcome ? (m.outcome.ok ? "goal" : "stop") : "";
  drawGantt(m);
  const lanes = document.getElementById("lanes");
  lanes.querySelectorAll("tr.lane").forEach((r) => r.remove());
  for (const a of LANES) {
    const tr = lanes.insertRow();
    tr.className = "lane";
    tr.insertCell().textContent = a;
    tr.insertCell().textContent = m.lanes[a] || (a === "robot" && m.paused ? "stopped" : "-");
  }
  document.getElementById("state").replaceChildren(
    ...m.state.map((atom) => {
      const li = document.createElement("li");
      li.textContent = `${atom[0]}(${atom.slice(1).join(", ")})`;
      return li;
    }));
  const body = document.querySelector("#plans tbody");
  body.replaceChildren(...m.plans.map((p) => {
    const tr = document.createElement("tr");
    for (const v of [p.time.toFixed(1), p.reason, p.ms.toFixed(2), p.status]) {
      tr.insertCell().textContent = v;
    }
    return tr;
  }));
  const log = document.getElementById("log");
  log.replaceChildren(...list.slice(-300).reverse().map((e) => {
    const li = document.createElement("li");
    li.className = e.kind;
    li.textContent = e.text;
    return li;
  }));
  if (!live) {
    document.getElementById("scrub").max = events.length;
    document.getElementById("scrub").value = shown === null ? events.length : shown;
    document.getElementById("scrub-label").textContent = `${list.length} / ${events.length} events`;
  }
}

function schedule() {
  if (!pending) {
    pending = true;
    requestAnimationFrame(render);
  }
}

async function send(gesture) {
  const note = document.getElementById("command-note");
  const res = await fetch("/api/command", {
    method: "POST",
    headers: { "Content-Type": "application/json", "X-HATP-Token": token || "" },
    body: JSON.stringify({ gesture }),
  });
  note.textContent = res.ok ? `sent ${gesture}` : `refused (${res.status}): ${(await res.json()).detail}`;
}

function setupButtons(info) {
  const box = document.getElementById("buttons");
  for (const b of info.buttons) {
    const btn = document.createElement("button");
    btn.textContent = b.gesture;
    btn.title = b.action ? `${b.command} ${b.action}` : b.command;
    btn.dataset.gesture = b.gesture;
    if (b.command === "stop") btn.className = "stop";
    btn.disabled = !info.live || !token;
    btn.addEventListener("click", () => send(b.gesture));
    box.append(btn);
  }
  document.getElementById("command-note").textContent = !info.live
    ? "a replay: commands are off"
    : token ? "" : "open the URL printed at start (with ?token=...) to send commands";
}

function setupReplay() {
  const box = document.getElementById("replay");
  box.hidden = false;
  const scrub = document.getElementById("scrub");
  scrub.addEventListener("input", () => { shown = Number(scrub.value); schedule(); });
  let timer = null;
  document.getElementById("play").addEventListener("click", () => {
    if (timer) { clearInterval(timer); timer = null; return; }
    shown = 0;
    timer = setInterval(() => {
      shown += 1;
      if (shown >= events.length) { shown = null; clearInterval(timer); timer = null; }
      schedule();
    }, 40);
  });
}

function connect() {
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.onmessage = (msg) => {
    const item = JSON.parse(msg.data);
    if (item.type === "history") events = item.events;
    else events.push(item.event);
    schedule();
  };
  ws.onclose = () => {
    const badge = document.getElementById("mode");
    badge.textContent = live ? "disconnected" : badge.textContent;
    if (live) setTimeout(connect, 2000);
  };
}

async function main() {
  const info = await (await fetch("/api/info")).json();
  live = info.live;
  document.getElementById("cell").textContent = info.cell;
  const badge = document.getElementById("mode");
  badge.textContent = live ? "live" : "replay";
  badge.className = `badge ${live ? "live" : "replay"}`;
  setupButtons(info);
  if (!live) setupReplay();
  connect();
}

main();
