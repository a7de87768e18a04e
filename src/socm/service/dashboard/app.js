// socm fleet dashboard: the contextual map and the live fleet, over the service's
// public API only (GET /me, /model, /robots, /tasks; POST /model/allocate, /tasks;
// the event stream over a WebSocket). No framework, no build step.

const $ = (id) => document.getElementById(id);
const SVG = "http://www.w3.org/2000/svg";
const UNIT = 40;                 // map cell size, in SVG units
const RENDER_EVERY = 50;         // ms between screen updates while events pour in
const MAX_TASK_ROWS = 200;       // rows drawn of the task table (the newest first)
const ROBOT_REFRESH = 5000;      // ms between re-reads of last-report times
// light fills, dark text on all (contrast >= 4.5:1), then golden-angle hues
const FILLS = ["#a6cee3", "#b2df8a", "#fb9a99", "#fdbf6f", "#cab2d6", "#ffff99",
               "#8dd3c7", "#fccde5", "#d9d9d9", "#bebada", "#ccebc5", "#ffed6f"];
const STROKES = ["#0b3d91", "#b30000", "#006d2c", "#6a3d9a", "#8c510a", "#01665e",
                 "#c51b7d", "#4d4d4d"];

const state = {
  token: null, me: null, model: null,
  robots: new Map(), tasks: new Map(),
  robotSeq: 0, taskSeq: 0, lastSeq: 0,     // what the snapshots and events reflect
  socket: null, retry: 0, dirty: { robots: new Set(), tasks: false, model: false },
  pending: [],                              // events applied, not yet on screen
  latencies: [], frameGaps: [], answer: null, detail: null,
};
window.socm = state;  // what the tests read: latencies (ms, event time -> on screen)

// -- the API -------------------------------------------------------------------------
async function api(method, path, body) {
  const response = await fetch(path, {
    method, headers: { Authorization: `Bearer ${state.token}`,
                       ...(body ? { "Content-Type": "application/json" } : {}) },
    body: body ? JSON.stringify(body) : undefined,
  });
  const data = response.status === 204 ? null : await response.json();
  if (!response.ok) {
    const error = new Error(data && data.message ? data.message : response.statusText);
    error.status = response.status;
    error.code = data && data.code;
    throw error;
  }
  return { data, seq: Number(response.headers.get("X-Socm-Seq") || 0) };
}

// -- signing in --------------------------------------------------------------------------
async function signIn(token) {
  state.token = token;
  try {
    state.me = (await api("GET", "/me")).data;
  } catch (error) {
    state.token = null;
    sessionStorage.removeItem("socm-token");
    $("sign-in-error").textContent = error.status === 401
      ? "That token is not known to this service." : `Cannot sign in: ${error.message}`;
    return;
  }
  sessionStorage.setItem("socm-token", token);
  $("sign-in-panel").hidden = true;
  $("board").hidden = false;
  $("sign-out").hidden = false;
  $("whoami").textContent = `${state.me.name} (${state.me.role})`;
  await load();
  connect();
  setInterval(refreshReports, ROBOT_REFRESH);
  setInterval(() => markAllRobots(), 1000);   // "last report" counts up
}

function showPlanner(name) {
  $("planner").textContent = `planner: ${name}`;
}

function canOperate() {
  return state.me && (state.me.role === "operator" || state.me.role === "admin");
}

async function load() {
  await loadModel();
  showPlanner((await api("GET", "/planner")).data.planner);
  const robots = await api("GET", "/robots");
  state.robots = new Map(robots.data.map((r) => [r.name, {
    ...r, silenced: r.state === "stale" && r.status === "offline" }]));
  state.robotSeq = robots.seq;
  state.tasks = new Map();
  endedOrder.length = 0;
  let after = null;
  for (;;) {  // every task the service lists, a page at a time
    const page = await api("GET", `/tasks?limit=1000${after ? `&after=${after}` : ""}`);
    if (after === null) state.taskSeq = page.seq;
    for (const task of page.data) {
      state.tasks.set(task.booking.id, task);
      if (!OPEN.includes(task.status)) retire(task.booking.id);
    }
    if (page.data.length < 1000) break;
    after = page.data[page.data.length - 1].booking.id;
  }
  state.lastSeq = Math.min(state.robotSeq, state.taskSeq);
  renderRobots(true);
  renderTasks();
}

async function loadModel() {
  state.model = (await api("GET", "/model")).data;
  drawMap();
  fillOptions();
}

// -- the event stream ----------------------------------------------------------------
function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const socket = new WebSocket(`${scheme}://${location.host}/events?after=${state.lastSeq}`);
  state.socket = socket;
  socket.onopen = () => {
    socket.send(JSON.stringify({ token: state.token }));
    setConnection("live", "Live");
  };
  socket.onmessage = (message) => {
    const event = JSON.parse(message.data);
    if (event.code) {  // refused: retrying would be refused again
      state.socket = null;
      setConnection("disconnected", `Disconnected: ${event.message} Sign in again.`);
      return;
    }
    state.retry = 0;  // (only once events flow: an open socket may still be refused)
    apply(event);
  };
  socket.onclose = (close) => {
    if (state.socket !== socket || !state.token) return;
    if (close.code === 4401 || close.code === 4400) {
      setConnection("disconnected", "Disconnected: the service refused this token.");
      return;
    }
    const wait = Math.min(4000, 250 * 2 ** state.retry++);
    setConnection("disconnected", `Disconnected; reconnecting in ${(wait / 1000).toFixed(1)} s`);
    setTimeout(() => { if (state.token) connect(); }, wait);
  };
}

function setConnection(kind, text) {
  $("connection").dataset.state = kind;
  $("connection").textContent = text;
}

// The fleet's events, applied as the service applies them. A snapshot already holds
// what happened up to its seq: the robot part of an event is skipped up to robotSeq,
// the task part up to taskSeq.
function apply(event) {
  if (event.seq <= state.lastSeq) return;
  state.lastSeq = event.seq;
  const robotsToo = event.seq > state.robotSeq;
  const tasksToo = event.seq > state.taskSeq;
  const d = event.data;
  const t = event.unix_millis_time;
  const robot = (name) => state.robots.get(name);
  const release = (taskId) => {  // by what the robots hold: the task record may be newer
    for (const r of state.robots.values()) {
      if (r.task_id === taskId) { r.task_id = null; state.dirty.robots.add(r.name); }
    }
  };
  switch (event.type) {
    case "robot_registered":
      if (robotsToo) {
        state.robots.set(event.robot, { name: event.robot, status: d.status, battery: d.battery,
          location: d.location, capabilities: d.capabilities, task_id: null,
          unix_millis_time: t, stale: false });
        state.dirty.robots.add(event.robot);
        state.dirty.model = true;
      }
      break;
    case "robot_removed":
      if (robotsToo) { state.robots.delete(event.robot); state.dirty.robots.add(event.robot);
                       state.dirty.model = true; }
      break;
    case "robot_reported": {
      const r = robot(event.robot);
      if (robotsToo && r) {
        for (const key of ["status", "battery", "location"]) if (key in d) r[key] = d[key];
        if ("capabilities" in d) { r.capabilities = d.capabilities; state.dirty.model = true; }
        if ("status" in d) r.silenced = event.reason.startsWith("stale");  // (the sweep's)
        if (event.reason.startsWith("stale")) r.stale = true;
        else { r.unix_millis_time = Math.max(r.unix_millis_time || 0, t); r.stale = false; }
        state.dirty.robots.add(event.robot);
      }
      break;
    }
    case "task_submitted":
      if (tasksToo) {
        state.tasks.set(event.task, {
          booking: { id: event.task, request_id: d.request_id, unix_millis_request_time: t,
                     priority: d.priority, labels: d.labels, requester: d.requester },
          query: d.query, policy: d.policy, status: "queued", assigned_to: [], coverage: null,
          missing: [], ranking: [], reason: event.reason });
        state.dirty.tasks = true;
      }
      break;
    case "model_changed":
      state.dirty.model = true;
      break;
    case "planner_changed":
      showPlanner(d.planner);
      break;
    case "robot_sent":  // on its way to wait for a team: the task itself is unchanged
      break;
    default: {
      const ending = ENDINGS.includes(event.type);
      if (robotsToo) {  // the robots' part, whether or not the page holds the task
        if (event.type === "task_dispatched") {
          for (const name of d.robots) {
            const r = robot(name);
            if (r) { r.task_id = event.task; state.dirty.robots.add(name); }
          }
        } else if (ending || event.type === "task_requeued") {
          release(event.task);
        }
      }
      const task = state.tasks.get(event.task);
      if (task && tasksToo) {
        if (event.type === "task_dispatched") {
          Object.assign(task, { status: "dispatched", assigned_to: d.robots,
                                coverage: d.coverage, missing: d.missing, ranking: d.ranking });
        } else if (event.type === "task_started") {
          task.status = "underway";
        } else if (event.type === "task_requeued") {
          Object.assign(task, { status: "queued", assigned_to: [] });
        } else if (ending) {
          task.status = event.type.slice(5);
          if (d.missing) task.missing = d.missing;
          retire(event.task);
        }
        task.reason = event.reason;
        state.dirty.tasks = true;
      }
      if (task && state.detail === event.task) showDetail(event.task);
    }
  }
  state.pending.push(t);
  schedule();
}

let scheduled = false;
function schedule() {
  if (scheduled) return;
  scheduled = true;
  setTimeout(() => requestAnimationFrame(flush), RENDER_EVERY);
}

function flush() {
  scheduled = false;
  if (state.dirty.model) { state.dirty.model = false; loadModel().catch(() => {}); }
  renderRobots(false);
  if (state.dirty.tasks) { state.dirty.tasks = false; renderTasks(); }
  const shown = Date.now();
  for (const t of state.pending) state.latencies.push(shown - t);
  if (state.latencies.length > 20000) state.latencies.splice(0, 10000);
  state.pending = [];
}

async function refreshReports() {  // heartbeats that change nothing send no event
  try {
    const robots = await api("GET", "/robots");
    for (const fresh of robots.data) {
      const r = state.robots.get(fresh.name);
      if (r) {
        r.unix_millis_time = fresh.unix_millis_time;
        r.stale = fresh.stale;
        r.silenced = fresh.state === "stale" && fresh.status === "offline";
      }
    }
    markAllRobots();
  } catch (error) { /* the stream says when the service is away */ }
}

// -- the map ---------------------------------------------------------------------------
function el(name, attrs = {}, text) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

function taskColour(index) {
  return index < FILLS.length ? FILLS[index] : `hsl(${(index * 137.5) % 360} 70% 82%)`;
}

function robotColour(index) {
  return STROKES[index % STROKES.length];
}

function drawMap() {
  const m = state.model;
  const svg = $("map");
  svg.replaceChildren();
  svg.setAttribute("viewBox", `0 0 ${m.cols * UNIT} ${m.rows * UNIT}`);
  const taskIndex = new Map(m.tasks.map((t, i) => [t, i]));
  const robotIndex = new Map(m.robots.map((r, i) => [r, i]));
  const units = el("g", { class: "units" });
  m.units.forEach((u, i) => {
    const r = Math.floor(i / m.cols), c = i % m.cols;
    const rect = el("rect", { class: "unit", x: c * UNIT, y: r * UNIT, width: UNIT,
      height: UNIT, fill: taskColour(taskIndex.get(u.task)), "data-unit": i,
      "data-task": u.task, "data-robot": u.robot ?? "" });
    const far = u.robot_distance == null ? "" : ` (distance ${u.robot_distance.toFixed(3)})`;
    rect.append(el("title", {}, `unit (${r}, ${c}): task ${u.task}; domain ${u.robot ?? "none"}${far}`));
    rect.addEventListener("mouseenter", () => {
      $("unit-info").textContent = `Unit (${r}, ${c}): task ${u.task}, domain of ${u.robot ?? "no robot"}${far}.`;
    });
    units.append(rect);
  });
  svg.append(units);
  // domains (Fig. 5): the edges between units of different owners, per robot
  for (const name of m.robots) {
    const g = el("g", { class: "domain", "data-robot": name });
    const colour = robotColour(robotIndex.get(name));
    let d = "", n = 0, sx = 0, sy = 0;
    m.units.forEach((u, i) => {
      if (u.robot !== name) return;
      const r = Math.floor(i / m.cols), c = i % m.cols, x = c * UNIT, y = r * UNIT;
      n += 1; sx += x + UNIT / 2; sy += y + UNIT / 2;
      const other = (rr, cc) => rr < 0 || cc < 0 || rr >= m.rows || cc >= m.cols
        || m.units[rr * m.cols + cc].robot !== name;
      if (other(r - 1, c)) d += `M${x} ${y}h${UNIT}`;
      if (other(r + 1, c)) d += `M${x} ${y + UNIT}h${UNIT}`;
      if (other(r, c - 1)) d += `M${x} ${y}v${UNIT}`;
      if (other(r, c + 1)) d += `M${x + UNIT} ${y}v${UNIT}`;
    });
    if (!n) continue;
    g.append(el("path", { d, stroke: colour }));
    g.append(el("text", { x: sx / n, y: sy / n + UNIT / 3, fill: colour }, shortRobot(name)));
    svg.append(g);
  }
  // one label per task, at its best-matching unit (Fig. 4)
  const stacked = new Map();
  for (const [task, [r, c]] of Object.entries(m.task_bmus)) {
    const k = stacked.get(r * m.cols + c) || 0;
    stacked.set(r * m.cols + c, k + 1);
    svg.append(el("text", { class: "task-label", x: c * UNIT + UNIT / 2,
                            y: r * UNIT + UNIT / 2 - 8 + 12 * k, "data-task": task }, task));
  }
  $("map-summary").textContent = `${m.rows} x ${m.cols} units; ${m.tasks.length} tasks; `
    + `${m.robots.length} robots' domains outlined.`;
  drawLegend(taskIndex, robotIndex);
  if (state.answer) highlight(state.answer.bmu);
}

function shortRobot(name) {
  const hash = name.match(/#\s*(\d+)$/);
  return hash ? `R${hash[1]}` : name.slice(0, 6);
}

function drawLegend(taskIndex, robotIndex) {
  const legend = $("legend");
  legend.replaceChildren();
  for (const [task, i] of taskIndex) {
    const item = document.createElement("span");
    const swatch = document.createElement("i");
    swatch.style.background = taskColour(i);
    item.append(swatch, task);
    legend.append(item);
  }
  for (const [name, i] of robotIndex) {
    const item = document.createElement("span");
    const line = document.createElement("b");
    line.className = "robot";
    line.style.borderColor = robotColour(i);
    item.append(line, `${shortRobot(name)} = ${name}`);
    legend.append(item);
  }
}

function highlight(bmu) {
  for (const old of document.querySelectorAll("#map .unit.bmu")) old.classList.remove("bmu");
  if (!bmu || !state.model) return;
  const unit = document.querySelector(`#map .unit[data-unit="${bmu[0] * state.model.cols + bmu[1]}"]`);
  if (unit) { unit.classList.add("bmu"); unit.parentNode.append(unit); }
}

// -- robots ----------------------------------------------------------------------------
const robotRows = new Map();

function ago(millis) {
  if (!millis) return "never";
  const s = Math.max(0, (Date.now() - millis) / 1000);
  return s < 60 ? `${s.toFixed(0)} s ago` : s < 3600 ? `${(s / 60).toFixed(0)} min ago`
    : `${(s / 3600).toFixed(1)} h ago`;
}

function renderRobots(all) {
  const body = $("robots").tBodies[0];
  const names = all ? [...state.robots.keys()] : [...state.dirty.robots];
  state.dirty.robots.clear();
  if (all) { body.replaceChildren(); robotRows.clear(); }
  for (const name of names) {
    const robot = state.robots.get(name);
    let row = robotRows.get(name);
    if (!robot) { if (row) { row.remove(); robotRows.delete(name); } continue; }
    if (!row) {
      row = body.insertRow();
      for (let i = 0; i < 6; i++) row.insertCell();
      row.cells[0].textContent = name;
      row.cells[1].className = "status";
      row.cells[5].className = "caps";
      row.dataset.robot = name;
      robotRows.set(name, row);
    }
    fillRobot(row, robot);
  }
  $("robot-count").textContent = `(${state.robots.size})`;
  drawSite();
}

function robotState(robot) {  // what an operator reads, as the service's RobotOut.state
  if (robot.status === "offline" && robot.silenced && robot.stale) return "stale";
  if (robot.status === "offline" || robot.status === "error") return robot.status;
  if (robot.stale) return "stale";
  return robot.task_id ? "working" : robot.status;
}

function fillRobot(row, robot) {
  row.className = `status-${robot.status}${robot.stale ? " stale" : ""}`;
  row.cells[1].textContent = robotState(robot);
  row.cells[2].textContent = robot.battery == null ? "-" : `${Math.round(robot.battery * 100)}%`;
  row.cells[3].textContent = robot.task_id ?? "-";
  row.cells[4].textContent = ago(robot.unix_millis_time);
  row.cells[5].textContent = Object.keys(robot.capabilities || {}).join(", ");
}

function markAllRobots() {
  for (const [name, row] of robotRows) {
    const robot = state.robots.get(name);
    if (robot) row.cells[4].textContent = ago(robot.unix_millis_time);
  }
}

function drawSite() {  // only when the fleet reports locations
  const located = [...state.robots.values()].filter((r) => r.location);
  const svg = $("site");
  svg.toggleAttribute("hidden", located.length === 0);  // (an SVG element has no .hidden)
  if (!located.length) return;
  const xs = located.map((r) => r.location.x), ys = located.map((r) => r.location.y);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const w = Math.max(1, x1 - x0), h = Math.max(1, y1 - y0), pad = 0.08;
  svg.setAttribute("viewBox", `${x0 - w * pad} ${y0 - h * pad} ${w * (1 + 2 * pad)} ${h * (1 + 2 * pad)}`);
  svg.replaceChildren();
  const r = Math.max(w, h) / 60;
  for (const robot of located) {
    const dot = el("circle", { cx: robot.location.x, cy: robot.location.y, r,
                              fill: robot.status === "offline" ? "#888" : "#0b5cad" });
    dot.append(el("title", {}, `${robot.name}: ${robot.status}${robot.task_id ? `, ${robot.task_id}` : ""}`));
    svg.append(dot);
  }
}

// -- tasks ------------------------------------------------------------------------------
const OPEN = ["queued", "dispatched", "underway"];
const ENDINGS = ["task_completed", "task_failed", "task_canceled"];
const KEEP_ENDED = 1000;         // ended tasks the page holds (as the service does)
const endedOrder = [];

function retire(id) {  // the first ended leave the page first
  endedOrder.push(id);
  while (endedOrder.length > KEEP_ENDED) {
    const old = endedOrder.shift();
    const task = state.tasks.get(old);
    if (task && !OPEN.includes(task.status)) state.tasks.delete(old);
  }
}

function queryText(query) {
  const [kind, value] = Object.entries(query)[0];
  const items = Array.isArray(value) ? value
    : typeof value === "object" ? Object.entries(value).map(([f, w]) => (w === 1 ? f : `${f}=${w}`))
    : [value];
  return kind === "task" ? items.join(", ") : `${kind}: ${items.join(", ")}`;
}

function renderTasks() {
  const filter = $("task-filter").value;
  const keep = filter === "all" ? () => true : filter === "open" ? (t) => OPEN.includes(t.status)
    : filter === "done" ? (t) => !OPEN.includes(t.status) : (t) => t.status === filter;
  const chosen = [];
  const all = [...state.tasks.values()];
  for (let i = all.length - 1; i >= 0 && chosen.length < MAX_TASK_ROWS; i--) {
    if (keep(all[i])) chosen.push(all[i]);
  }
  const body = $("tasks").tBodies[0];
  const rows = chosen.map(taskRow);
  body.replaceChildren(...rows);
  const matching = all.filter(keep).length;
  $("task-count").textContent = `(${state.tasks.size})`;
  $("task-more").textContent = matching > chosen.length
    ? `Showing the newest ${chosen.length} of ${matching}.` : "";
}

function taskRow(task) {
  const row = document.createElement("tr");
  row.dataset.task = task.booking.id;
  const cells = [task.booking.id, queryText(task.query), task.status,
                 task.assigned_to.join(", ") || "-",
                 task.coverage == null ? "-" : task.coverage.toFixed(2),
                 task.missing.join(", ") || "-"];
  for (const text of cells) row.insertCell().textContent = text;
  row.cells[2].className = `status status-${task.status}`;
  const actions = row.insertCell();
  const details = document.createElement("button");
  details.type = "button";
  details.className = "secondary";
  details.textContent = "Details";
  details.setAttribute("aria-label", `Details of ${task.booking.id}`);
  details.addEventListener("click", () => showDetail(task.booking.id));
  actions.append(details);
  if (OPEN.includes(task.status)) {
    const cancel = document.createElement("button");
    cancel.type = "button";
    cancel.textContent = "Cancel";
    cancel.setAttribute("aria-label", `Cancel ${task.booking.id}`);
    cancel.disabled = !canOperate();
    cancel.addEventListener("click", () => cancelTask(task.booking.id));
    actions.append(" ", cancel);
  }
  return row;
}

async function cancelTask(id) {
  $("task-error").textContent = "";
  try { await api("POST", `/tasks/${encodeURIComponent(id)}/cancel`); } catch (error) {
    $("task-error").textContent = `${id}: ${error.message}`;
  }
}

let detailRequest = 0;

async function showDetail(id) {
  state.detail = id;
  const asked = ++detailRequest;
  const task = state.tasks.get(id);
  const box = $("task-detail");
  if (!task) { box.textContent = ""; return; }
  let history = [];
  try {  // this task's events, from the log
    const response = await fetch(`/events?task=${encodeURIComponent(id)}&limit=1000`,
                                 { headers: { Authorization: `Bearer ${state.token}` } });
    if (response.ok) history = await response.json();  // a JSON page of its events
  } catch (error) { /* shown without its history */ }
  if (asked !== detailRequest) return;  // a later request answers instead
  const heading = document.createElement("h3");
  heading.textContent = `${id}: ${task.status}`;
  const facts = document.createElement("p");
  facts.textContent = `${queryText(task.query)}; robots ${task.assigned_to.join(", ") || "none"}; `
    + `coverage ${task.coverage == null ? "-" : task.coverage.toFixed(2)}; `
    + `missing ${task.missing.join(", ") || "nothing"}.`;
  const list = document.createElement("ol");
  for (const e of history) {
    const item = document.createElement("li");
    item.textContent = `${new Date(e.unix_millis_time).toLocaleTimeString()} ${e.type.replace("task_", "")}`
      + `${e.robot ? ` (${e.robot})` : ""}: ${e.reason}`;
    list.append(item);
  }
  box.replaceChildren(heading, facts, list);
}

// -- asking the map ------------------------------------------------------------------
function askedQuery() {
  const kind = $("ask-kind").value;
  const text = $("ask-text").value.trim();
  if (kind === "task" || kind === "symbol") return { [kind]: text };
  return { [kind]: text.split(",").map((f) => f.trim()).filter(Boolean) };
}

function fillOptions() {
  const kind = $("ask-kind").value;
  const list = $("ask-options");
  list.replaceChildren();
  if (!state.model) return;
  let choices;
  if (kind === "task" || kind === "symbol") {
    choices = state.model.tasks;
  } else {  // complete the last item of a comma-separated list
    const typed = $("ask-text").value;
    const head = typed.includes(",") ? typed.slice(0, typed.lastIndexOf(",") + 1) + " " : "";
    choices = state.model.features.map((f) => head + f);
  }
  for (const choice of choices) {
    const option = document.createElement("option");
    option.value = choice;
    list.append(option);
  }
}

async function ask(event) {
  event.preventDefault();
  $("ask-error").textContent = "";
  try {
    const body = { ...askedQuery(), policy: $("ask-policy").value };
    state.answer = (await api("POST", "/model/allocate", body)).data;
    state.asked = body;
  } catch (error) {
    state.answer = null;
    $("ask-error").textContent = error.message;
    $("answer").replaceChildren();
    $("dispatch").disabled = true;
    highlight(null);
    return;
  }
  showAnswer(state.answer);
  $("dispatch").disabled = !canOperate();
}

function showAnswer(a) {
  const box = $("answer");
  const head = document.createElement("p");
  head.textContent = `${a.robot ?? "nobody"}: coverage ${a.coverage.toFixed(2)}; `
    + `best-matching unit (${a.bmu[0]}, ${a.bmu[1]}), nearest task ${a.nearest_task}`
    + (a.confidence == null ? "." : `; confidence ${a.confidence.toFixed(2)}.`);
  const parts = [head];
  const recalled = Object.entries(a.recalled);
  if (recalled.length) {
    const p = document.createElement("p");
    p.textContent = "Recalled: " + recalled.map(([f, w]) => `${f} ${w.toFixed(2)}`).join(", ");
    parts.push(p);
  }
  if (a.candidates && a.candidates.length) {
    const p = document.createElement("p");
    p.textContent = "Likely tasks: " + a.candidates.slice(0, 5)
      .map((c) => `${c.task} ${(100 * c.probability).toFixed(0)}%`).join(", ");
    parts.push(p);
  }
  const table = document.createElement("table");
  table.id = "ranking";
  table.createCaption().textContent = "Ranking";
  const header = table.createTHead().insertRow();
  for (const name of ["Robot", "Coverage", "Distance"]) {
    const th = document.createElement("th");
    th.scope = "col";
    th.textContent = name;
    header.append(th);
  }
  const body = table.createTBody();
  for (const r of a.ranking.slice(0, 20)) {
    const row = body.insertRow();
    row.insertCell().textContent = r.robot;
    row.insertCell().textContent = r.coverage.toFixed(2);
    row.insertCell().textContent = r.distance.toFixed(3);
  }
  parts.push(table);
  box.replaceChildren(...parts);
  highlight(a.bmu);
}

async function dispatch() {
  if (!state.asked) return;
  $("ask-error").textContent = "";
  try {
    const task = (await api("POST", "/tasks", state.asked)).data;
    if (!state.tasks.has(task.booking.id)) state.tasks.set(task.booking.id, task);
    state.dirty.tasks = true;
    schedule();
    const p = document.createElement("p");
    p.id = "dispatched";
    p.textContent = `${task.booking.id}: ${task.status}${task.assigned_to.length
      ? ` to ${task.assigned_to.join(", ")}` : ""}.`;
    $("answer").prepend(p);
  } catch (error) {
    $("ask-error").textContent = error.message;
  }
}

// -- wiring ------------------------------------------------------------------------------
function frameWatch(last) {  // how smooth the page stays: gaps between frames, in ms
  requestAnimationFrame((now) => {
    if (last !== undefined) state.frameGaps.push(now - last);
    if (state.frameGaps.length > 20000) state.frameGaps.splice(0, 10000);
    frameWatch(now);
  });
}

document.addEventListener("DOMContentLoaded", () => {
  $("sign-in").addEventListener("submit", (event) => {
    event.preventDefault();
    $("sign-in-error").textContent = "";
    signIn($("token").value.trim());
  });
  $("sign-out").addEventListener("click", () => {
    sessionStorage.removeItem("socm-token");
    state.token = null;
    if (state.socket) state.socket.close();
    location.reload();
  });
  $("ask").addEventListener("submit", ask);
  $("dispatch").addEventListener("click", dispatch);
  $("ask-kind").addEventListener("change", fillOptions);
  $("ask-text").addEventListener("input", () => {
    if (["requires", "cue"].includes($("ask-kind").value)) fillOptions();
  });
  $("task-filter").addEventListener("change", renderTasks);
  frameWatch();
  const saved = sessionStorage.getItem("socm-token");
  if (saved) signIn(saved);
});
