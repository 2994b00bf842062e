// The hatp dashboard: a model folded from the event stream, drawn as SVG, no libraries.
"use strict";

const SVG_NS = "http://www.w3.org/2000/svg";
// The cell's agents (GET /api/info), in lane order; an agent only its events show joins at the end.
let LANES = ["human", "robot"];
let ROBOTS = ["robot"];
// The token came in the URL printed at start and is now a cookie the script cannot read (sent
// with every request of the page): out of the address bar, history and bookmarks it goes.
if (new URLSearchParams(location.search).has("token")) history.replaceState(null, "", "/");
let events = [];
let live = false;
let shown = null; // null: every event; a number: the replay's position
let pending = false;

// A mode's agents: "both" is the default crew's pair, any other team is joined by "+".
function agentsOf(mode) {
  const agents = mode === "both" ? ["human", "robot"] : String(mode).split("+");
  for (const a of agents) if (!LANES.includes(a)) LANES.push(a);
  return agents;
}

// A bar's colour from the scheme (set as an attribute: a team's name is no CSS identifier).
function fillOf(mode) {
  return scheme.modes[mode] || "#9e9e9e";
}

// Folds the events the way hatp.execution.timeline.run_chart does for the run Gantt; which
// mark an event is (e.mark) and where a mark goes (scheme.marks[k].row) come from the server.
function fold(list) {
  const m = { time: 0, planned: {}, executed: [], open: {}, lanes: {}, state: [], plans: [],
              done: new Set(), outcome: null, paused: false, marks: [], stops: [],
              stoppedAt: {} };
  for (const e of list) {
    m.time = Math.max(m.time, e.time);
    const d = e.data || {};
    const row = e.mark ? scheme.marks[e.mark].row : null;
    if (row && row !== "lane") {
      const note = (e.kind === "command" ? d.gesture : d.reason) || "";
      m.marks.push({ kind: e.mark, time: e.time, row, note, text: e.text });
    } else if (row && m.open[e.task]) {
      m.marks.push({ kind: e.mark, time: e.time, mode: m.open[e.task].mode, text: e.text });
    }
    switch (e.kind) {
      case "plan": {
        m.plans.push({ time: e.time, reason: d.reason, ms: d.planning_ms, status: d.status });
        const now = new Set();
        for (const [task, mode, start, end] of d.tasks) {
          m.planned[task] = { mode, start, end };
          agentsOf(mode); // a lane for each of its agents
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
          m.executed.push({ ...run, end: e.time, outcome: e.mark });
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
      // A stop names its robots (d.agents) or stands for every robot (key ""), as run_chart.
      case "stop": {
        const key = (d.agents || []).join("+");
        if (!(key in m.stoppedAt)) m.stoppedAt[key] = e.time;
        m.paused = true;
        break;
      }
      case "resume": {
        const named = (d.agents || []).join("+");
        for (const key of Object.keys(m.stoppedAt)) {
          if (named && key !== named) continue;
          m.stops.push([m.stoppedAt[key], e.time, key]);
          delete m.stoppedAt[key];
        }
        m.paused = Object.keys(m.stoppedAt).length > 0;
        break;
      }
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

// The colour scheme of hatp.colours, from /api/info: the page holds no copy of its own.
let scheme = { modes: {}, marks: {}, now: "" };

// A mark's shape (scheme.marks[kind].symbol), centred on (cx, cy), size px across.
function symbol(kind, cx, cy, size) {
  const st = scheme.marks[kind];
  const r = size / 2;
  const poly = (pts) => el("polygon", { points: pts.map((p) => p.join(",")).join(" "),
                                        fill: st.colour, stroke: "white", "stroke-width": 0.8 });
  const g = el("g", { class: `mark ${kind}`, "data-kind": kind });
  switch (st.symbol) {
    case "cross": {
      const d = `M${cx - r},${cy - r}L${cx + r},${cy + r}M${cx - r},${cy + r}L${cx + r},${cy - r}`;
      g.append(el("path", { d, stroke: "white", "stroke-width": 5, fill: "none" }));
      g.append(el("path", { d, stroke: st.colour, "stroke-width": 3, fill: "none" }));
      break;
    }
    case "bar":
      g.append(el("line", { x1: cx, x2: cx, y1: cy - r - 1, y2: cy + r + 1, stroke: st.colour,
                            "stroke-width": 3.5 }));
      break;
    case "octagon":
      g.append(poly([...Array(8).keys()].map((k) => {
        const a = Math.PI / 8 + (k * Math.PI) / 4;
        return [cx + r * Math.cos(a), cy + r * Math.sin(a)];
      })));
      break;
    case "triangle": g.append(poly([[cx - r, cy - r], [cx + r, cy - r], [cx, cy + r]])); break;
    case "diamond": g.append(poly([[cx, cy - r], [cx + r, cy], [cx, cy + r], [cx - r, cy]])); break;
    default: g.append(poly([[cx - r, cy - r], [cx + r, cy - r], [cx + r, cy + r], [cx - r, cy + r]]));
  }
  return g;
}

// Stripes for the hatched attempt bars ("//": one way, "xx": both), once per page.
function setupScheme(info) {
  scheme = info.scheme;
  const root = document.documentElement.style;
  for (const [mode, colour] of Object.entries(scheme.modes)) root.setProperty(`--${mode}`, colour);
  for (const [kind, st] of Object.entries(scheme.marks)) root.setProperty(`--mark-${kind}`, st.colour);
  root.setProperty("--now", scheme.now);
  const defs = document.querySelector("#gantt-defs defs");
  for (const [kind, st] of Object.entries(scheme.marks)) {
    if (!st.hatch) continue;
    const pat = el("pattern", { id: `hatch-${kind}`, width: 6, height: 6,
                                patternUnits: "userSpaceOnUse" });
    const line = (d) => el("path", { d, stroke: st.colour, "stroke-width": 1.2 });
    if (st.hatch.includes("/") || st.hatch.includes("x")) pat.append(line("M-1,7L7,-1"));
    if (st.hatch.includes("\\") || st.hatch.includes("x")) pat.append(line("M-1,-1L7,7"));
    defs.append(pat);
  }
  const legend = document.getElementById("legend");
  const item = (kind, swatch, label) => {
    const span = document.createElement("span");
    span.className = "legend-item";
    span.dataset.kind = kind;
    span.append(swatch, label);
    legend.append(span);
  };
  const icon = (...nodes) => {
    const svg = el("svg", { width: 30, height: 16, viewBox: "0 0 30 16" });
    svg.append(...nodes);
    return svg;
  };
  for (const mode of Object.keys(scheme.modes)) {
    item(mode, icon(el("rect", { x: 1, y: 2, width: 28, height: 12, fill: fillOf(mode),
                                 class: `executed ${mode}` })),
         mode);
  }
  item("planned", icon(el("rect", { x: 1, y: 2, width: 28, height: 12, class: "planned robot" })),
       "planned (faded; below it: executed)");
  for (const [kind, st] of Object.entries(scheme.marks)) {
    const nodes = [];
    if (st.hatch) {
      nodes.push(el("rect", { x: 1, y: 2, width: 18, height: 12, fill: "white", stroke: st.colour,
                              "stroke-width": 1.5 }),
                 el("rect", { x: 1, y: 2, width: 18, height: 12, fill: `url(#hatch-${kind})` }),
                 symbol(kind, 19, 8, 10));
    } else if (kind === "stop") {
      nodes.push(el("rect", { x: 1, y: 1, width: 28, height: 14, class: "stop-span" }),
                 symbol(kind, 8, 8, 11));
    } else {
      nodes.push(symbol(kind, 15, 8, 11));
    }
    item(kind, icon(...nodes), st.label);
  }
  item("now", icon(el("line", { x1: 15, x2: 15, y1: 0, y2: 16, class: "now" })), "now");
}

function drawGantt(m) {
  const svg = document.getElementById("gantt");
  const width = svg.clientWidth || 1200;
  const left = 120, right = 15, top = 20, rowH = 24, gap = 14;
  const rows = {};
  LANES.forEach((lane, k) => {
    const y0 = top + k * (2 * rowH + gap);
    rows[lane] = { planned: y0, executed: y0 + rowH };
  });
  const marksTop = top + LANES.length * (2 * rowH + gap);
  const rowY = { operator: marksTop, planner: marksTop + rowH };
  const bottom = rowY.planner + rowH + 4;
  const height = bottom + 22;
  svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
  svg.setAttribute("height", height);
  svg.replaceChildren();
  const bars = Object.entries(m.planned).map(([task, p]) => p.end);
  const tmax = Math.max(10, m.time, ...bars) * 1.03;
  const x = (t) => left + (t / tmax) * (width - left - right);
  const step = niceStep(tmax);
  for (let t = 0; t <= tmax; t += step) {
    svg.append(el("line", { x1: x(t), x2: x(t), y1: top - 5, y2: bottom, stroke: "#eee" }));
    svg.append(el("text", { x: x(t), y: bottom + 14, class: "axis", "text-anchor": "middle" },
                  `${t}s`));
  }
  for (const lane of LANES) {
    svg.append(el("text", { x: 5, y: rows[lane].planned + 16, class: "lane-label" },
                  `${lane} · planned`));
    svg.append(el("text", { x: 5, y: rows[lane].executed + 16, class: "lane-label" },
                  `${lane} · executed`));
  }
  for (const [name, y] of Object.entries(rowY)) {
    svg.append(el("line", { x1: left, x2: width - right, y1: y + rowH / 2, y2: y + rowH / 2,
                            class: "row-line" }));
    svg.append(el("text", { x: 5, y: y + 16, class: "lane-label" }, name));
  }
  const open = Object.entries(m.stoppedAt).map(([key, since]) => [since, m.time, key]);
  for (const [start, end, key] of [...m.stops, ...open]) {
    for (const robot of (key ? key.split("+") : ROBOTS).filter((a) => rows[a])) {
      const r = el("rect", { x: x(start), y: rows[robot].executed,
                             width: Math.max(1, x(end) - x(start)), height: rowH,
                             class: "stop-span" });
      r.append(el("title", {}, `${robot} stopped ${start.toFixed(1)}–${end.toFixed(1)} s`));
      svg.append(r);
    }
  }
  const bar = (task, mode, start, end, kind, extra) => {
    for (const lane of agentsOf(mode).filter((a) => rows[a])) {
      const y = rows[lane][kind] + 2;
      const w = Math.max(1, x(end) - x(start));
      const r = el("rect", { x: x(start), y, width: w, height: rowH - 4, fill: fillOf(mode),
                              class: `${kind} ${mode} ${extra || ""}`, "data-task": task });
      r.append(el("title", {}, `${task} (${mode}${extra ? ", " + extra : ""}) ` +
                               `${start.toFixed(1)}–${end.toFixed(1)} s`));
      svg.append(r);
      if (extra && scheme.marks[extra]) {
        svg.append(el("rect", { x: x(start), y, width: w, height: rowH - 4, class: "hatch",
                                fill: `url(#hatch-${extra})` }));
      }
      if (w > task.length * 5) {
        svg.append(el("text", { x: x(start) + 2, y: y + 13, class: "bar-label" }, task));
      }
    }
  };
  for (const [task, p] of Object.entries(m.planned)) bar(task, p.mode, p.start, p.end, "planned");
  for (const s of m.executed) bar(s.task, s.mode, s.start, s.end, "executed", s.outcome);
  for (const s of Object.values(m.open)) bar(s.task, s.mode, s.start, m.time, "executed", "running");
  const up = {};
  for (const mk of m.marks) {
    const places = mk.mode ? agentsOf(mk.mode).filter((a) => rows[a])
                                           .map((lane) => rows[lane].executed + 2)
                           : [rowY[mk.row] + rowH / 2];
    for (const cy of places) {
      const g = symbol(mk.kind, x(mk.time), cy, mk.mode ? 11 : 13);
      g.append(el("title", {}, mk.text));
      svg.append(g);
    }
    if (mk.note) {
      // Notes on a row go above and below in turn, so close ones stay readable.
      up[mk.row] = !up[mk.row];
      svg.append(el("text", { x: x(mk.time) + 7, y: places[0] + (up[mk.row] ? -3 : 10),
                              class: `mark-note ${mk.kind}` }, mk.note));
    }
  }
  svg.append(el("line", { x1: x(m.time), x2: x(m.time), y1: top - 8, y2: bottom, class: "now" }));
  const present = new Set(m.marks.map((mk) => mk.kind));
  if (m.stops.length || Object.keys(m.stoppedAt).length) present.add("stop");
  document.querySelectorAll("#legend .legend-item").forEach((item) => {
    item.classList.toggle("absent", item.dataset.kind in scheme.marks &&
                                    !present.has(item.dataset.kind));
  });
}

function render() {
  pending = false;
  const list = shown === null ? events : events.slice(0, shown);
  const m = fold(list);
  document.getElementById("clock").textContent = `t = ${m.time.toFixed(1)} s`;
  const out = document.getElementById("outcome");
  const named = Object.keys(m.stoppedAt).filter((key) => key).join(", ");
  out.textContent = m.outcome ? m.outcome.text
    : "" in m.stoppedAt ? "robot lane stopped" : named ? `${named} stopped` : "";
  out.className = m.outcome ? (m.outcome.ok ? "goal" : "stop") : "";
  drawGantt(m);
  const lanes = document.getElementById("lanes");
  lanes.querySelectorAll("tr.lane").forEach((r) => r.remove());
  for (const a of LANES) {
    const tr = lanes.insertRow();
    tr.className = "lane";
    tr.insertCell().textContent = a;
    const stopped = ROBOTS.includes(a) &&
      Object.keys(m.stoppedAt).some((key) => !key || key.split("+").includes(a));
    tr.insertCell().textContent = m.lanes[a] || (stopped ? "stopped" : "-");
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
  note.textContent = `sending ${gesture}…`;
  const res = await fetch("/api/command", {
    method: "POST",
    headers: { "Content-Type": "application/json" },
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
    btn.disabled = !info.live;
    btn.addEventListener("click", () => send(b.gesture));
    box.append(btn);
  }
  document.getElementById("command-note").textContent = info.live ? "" : "a replay: commands are off";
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
  LANES = info.agents.map((a) => a.name);
  ROBOTS = info.agents.filter((a) => a.kind === "robot").map((a) => a.name);
  setupScheme(info);
  setupButtons(info);
  if (!live) setupReplay();
  connect();
}

main();
