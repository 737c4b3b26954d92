// The coopt dashboard: experiments and workers polled from the REST API, the
// selected experiment's best-so-far curves and latest evaluations live from
// its Server-Sent Events (/experiments/{id}/events). No framework, no CDN.
"use strict";

const POLL_MS = 1000;
const GRID_POINTS = 100;
const LATEST_ROWS = 15;
const FIGURE_REFRESH_MS = 30000;
const TOKEN_KEY = "coopt-token";  // sessionStorage: the token a user typed for changes
const COLOURS = ["#2f6fdf", "#d9480f", "#2b8a3e", "#862e9c", "#c2255c", "#1098ad", "#e67700", "#495057"];

const state = {
  selected: null,        // experiment id whose curves are drawn
  pinned: false,         // the user clicked a row: keep it selected
  source: null,          // EventSource of the selected experiment
  runs: new Map(),       // run_id -> {configuration, points: [[steps_total, best]], upTo: steps known}
  seen: new Set(),       // task ids already drawn (a reconnect replays events)
  latest: [],            // newest evaluations first
  totalSteps: 0,
  plot: null,
  plotConfigurations: "",
  hidden: new Set(),     // configurations the user hid from the chart (by their legend entry), in any experiment
  redrawPending: false,
  figures: [],           // names of the report's figures shown for the selected experiment
  figuresAt: 0,          // when the figures were last requested (0: not yet for this experiment)
  figuresPending: 0,     // drawings asked for and not loaded yet
  bests: new Map(),      // configuration -> its best quality row so far (an evaluation event's data)
  designsShown: new Map(), // configuration -> "run_id/design_id" of the design asked for
  designsAt: 0,          // when the designs were last asked for (0: not yet for this experiment)
  designsPending: 0,     // designs asked for and not loaded yet
  still: null,           // task_id of the latest evaluation whose still is shown
  stopped: false,        // the selected experiment's stream ended: every evaluation is in
  selectedStatus: null,
};

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (key === "class") node.className = value;
    else node.setAttribute(key, value);
  }
  for (const child of children) node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  return node;
}

function number(value, digits = 4) {
  return value === null || value === undefined ? "–" : Number(value).toPrecision(digits);
}

function count(value) {
  return Number(value).toLocaleString("en");
}

async function getJSON(path) {
  const response = await fetch(path, { headers: { Accept: "application/json" } });
  if (!response.ok) throw new Error(`${path}: HTTP ${response.status}`);
  return response.json();
}

// ---- experiments and workers (polled) ------------------------------------------

// Rows are rebuilt only when the experiments or their statuses change; otherwise their
// numbers are updated in place, so a click (on a row or its cancel button) is never lost
// to a row replaced between the press and the release.
function renderExperiments(experiments) {
  const body = document.querySelector("#experiments tbody");
  document.getElementById("no-experiments").hidden = experiments.length > 0;
  const key = experiments.map((x) => `${x.id}:${x.status}`).join("|");
  if (body.dataset.key !== key) {
    body.replaceChildren(...experiments.map(experimentRow));
    body.dataset.key = key;
  }
  experiments.forEach((x, i) => updateExperimentRow(body.children[i], x));
  if (!state.pinned && experiments.length) {
    const running = experiments.filter((x) => x.status === "running");
    const pick = running.length ? running[running.length - 1] : experiments[experiments.length - 1];
    if (pick.id !== state.selected) select(pick);
  }
  refreshFigures();
}

function experimentRow(x) {
  const links = el("td", { class: "links" },
    el("a", { href: x.links.evaluations }, "parquet"),
    el("a", { href: x.links.summary }, "summary"),
    el("a", { href: x.links.figures.best_so_far, target: "_blank" }, "figure"));
  if (x.status === "running") {
    const cancel = el("button", { class: "cancel", "data-id": x.id, title: "stop dispatching; the log so far is kept" }, "cancel");
    cancel.addEventListener("click", (event) => { event.stopPropagation(); cancelExperiment(x.id); });
    links.append(cancel);
  }
  const row = el("tr", { "data-id": x.id },
    el("td", {}, x.id),
    el("td", { class: `status-${x.status}` }, x.error ? `${x.status}: ${x.error}` : x.status),
    el("td", {}, el("progress", { "data-id": x.id }), el("span", { class: "steps" })),
    el("td", { class: "num designs" }),
    el("td", { class: "best" }),
    links);
  row.addEventListener("click", (event) => {
    if (event.target.tagName === "A") return;
    state.pinned = true;
    select(x);
  });
  return row;
}

function updateExperimentRow(row, x) {
  row.classList.toggle("selected", x.id === state.selected);
  const progress = row.querySelector("progress");
  progress.max = x.steps_total;
  progress.value = x.steps_used;
  progress.setAttribute("max", String(x.steps_total));
  progress.setAttribute("value", String(x.steps_used));
  row.querySelector(".steps").textContent = `${count(x.steps_used)} / ${count(x.steps_total)}`;
  row.querySelector(".designs").textContent = x.designs;
  row.querySelector(".best").replaceChildren(
    ...Object.entries(x.best).map(([label, value]) => el("span", {}, `${label}: ${number(value)}`)));
  if (x.id === state.selected) {
    if (state.selectedStatus === "running" && x.status !== "running") state.figuresAt = state.designsAt = 0;  // the final ones
    state.selectedStatus = x.status;
  }
}

function renderWorkers(workers) {
  // Actors grouped by the Ray node they run on, so a lost or new node shows at a glance.
  const body = document.querySelector("#workers tbody");
  const nodes = new Map();
  for (const w of workers) nodes.set(w.node_id, [...(nodes.get(w.node_id) || []), w]);
  const rows = [];
  for (const [node, actors] of nodes) {
    const busy = actors.reduce((sum, w) => sum + w.busy_fraction, 0) / actors.length;
    rows.push(el("tr", { class: "node" },
      el("th", { colspan: "4" }, `node ${node.slice(0, 8)} · ${actors.length} actor${actors.length > 1 ? "s" : ""} · ${(100 * busy).toFixed(0)}% busy`)));
    for (const w of actors) rows.push(el("tr", { class: "worker" },
      el("td", {}, w.worker),
      el("td", {}, w.node_id.slice(0, 8)),
      el("td", {}, w.task_id || "idle"),
      el("td", {}, el("span", { class: "busy", title: `${(100 * w.busy_fraction).toFixed(0)}% busy` },
        el("div", { style: `width: ${(100 * w.busy_fraction).toFixed(1)}%` })),
        ` ${(100 * w.busy_fraction).toFixed(0)}%`)));
  }
  body.replaceChildren(...rows);
}

// A change needs the coordinator's token when it has one: ask for it once per tab.
async function cancelExperiment(id) {
  const post = (token) => fetch(`/experiments/${encodeURIComponent(id)}/cancel`, {
    method: "POST", headers: token ? { Authorization: `Bearer ${token}` } : {},
  });
  let token = sessionStorage.getItem(TOKEN_KEY);
  let response = await post(token);
  if (response.status === 401) {
    token = window.prompt("This coordinator needs its token (COOPT_TOKEN) to cancel an experiment:");
    if (!token) return;
    response = await post(token);
    if (response.ok) sessionStorage.setItem(TOKEN_KEY, token);
  }
  const health = document.getElementById("health");
  if (!response.ok) {
    const body = await response.json().catch(() => ({}));
    health.textContent = `cancel ${id}: ${body.detail || `HTTP ${response.status}`}`;
    health.className = "badge bad";
  }
}

async function poll() {
  const health = document.getElementById("health");
  try {
    const [experiments, workers, status] = await Promise.all([getJSON("/experiments"), getJSON("/workers"), getJSON("/healthz")]);
    renderExperiments(experiments);
    renderWorkers(workers);
    health.textContent = `workers ${status.pool}: ${status.workers} · running ${status.experiments_running}`;
    health.className = status.pool === "failed" ? "badge bad" : "badge ok";
  } catch (error) {
    health.textContent = "coordinator unreachable";
    health.className = "badge bad";
  }
  setTimeout(poll, POLL_MS);
}

// ---- the selected experiment (Server-Sent Events) ------------------------------

// The report's figures the dashboard shows, by the names in an experiment's links (the server's
// list); the workers' timeline is left to the Workers table, which is live.
function shownFigures(x) {
  return Object.keys(x.links.figures).filter((name) => name !== "workers");
}

function select(x) {
  const id = x.id;
  const runTotalSteps = x.steps_total / Math.max(x.runs.length, 1);
  if (state.source) state.source.close();
  Object.assign(state, { selected: id, runs: new Map(), seen: new Set(), latest: [], totalSteps: runTotalSteps, figures: shownFigures(x), figuresAt: 0, figuresPending: 0, bests: new Map(), designsShown: new Map(), designsAt: 0, designsPending: 0, still: null, stopped: false, selectedStatus: null });
  document.getElementById("chart-title").textContent = id;
  document.getElementById("figures-title").textContent = id;
  document.getElementById("designs-title").textContent = id;
  document.getElementById("figures").replaceChildren();
  document.getElementById("designs").replaceChildren();
  document.getElementById("still").hidden = true;
  for (const row of document.querySelectorAll("#experiments tbody tr")) row.classList.toggle("selected", row.dataset.id === id);
  const source = new EventSource(`/experiments/${encodeURIComponent(id)}/events`);
  source.addEventListener("evaluation", (message) => onEvaluation(JSON.parse(message.data).data));
  source.addEventListener("run_finished", (message) => onRunFinished(JSON.parse(message.data).data));
  source.addEventListener("status", () => {  // the experiment stopped: nothing more will come
    source.close();
    state.stopped = true;
    scheduleRedraw();
  });
  state.source = source;
  scheduleRedraw();
}

function runState(id, configuration) {
  if (!state.runs.has(id)) state.runs.set(id, { configuration, points: [], upTo: 0 });
  return state.runs.get(id);
}

function onEvaluation(row) {
  if (state.seen.has(row.task_id)) return;
  state.seen.add(row.task_id);
  state.totalSteps = row.total_steps;
  const current = runState(row.run_id, row.configuration);
  current.upTo = Math.max(current.upTo, row.steps_total);  // a curve goes no further than its run has
  if (row.quality) current.points.push([row.steps_total, row.best_fitness]);
  const best = state.bests.get(row.configuration);
  if (row.quality && row.fitness !== null && (!best || row.fitness > best.fitness)) state.bests.set(row.configuration, row);
  state.latest.unshift(row);
  state.latest.length = Math.min(state.latest.length, LATEST_ROWS);
  scheduleRedraw();
}

function onRunFinished(data) {
  const current = state.runs.get(data.run_id);
  if (current) current.upTo = state.totalSteps;  // a finished run's best stays as it is
  scheduleRedraw();
}

function scheduleRedraw() {
  if (state.redrawPending) return;
  state.redrawPending = true;
  setTimeout(() => { state.redrawPending = false; redraw(); }, 200);
}

function redraw() {
  renderLatest();
  drawCurves();
  refreshFigures();
  refreshDesigns();
}

// The report's figures exist once the experiment has rows; while it runs they are asked
// for again now and then (the coordinator redraws them from the rows so far). A figure
// shows a placeholder until its first drawing has loaded; a new drawing replaces the
// shown one only once it has loaded, and is not asked for while the last one is still
// being drawn.
function refreshFigures() {
  if (!state.selected || !state.latest.length || state.figuresPending) return;
  const now = Date.now();
  const running = state.selectedStatus === "running";
  if (state.figuresAt && (!running || now - state.figuresAt < FIGURE_REFRESH_MS)) return;
  state.figuresAt = now;
  const selected = state.selected;
  const id = encodeURIComponent(selected);
  const container = document.getElementById("figures");
  if (!container.children.length) {
    container.replaceChildren(...state.figures.map((name) => el("figure", { "data-name": name },
      el("a", { href: `/experiments/${id}/figures/${name}.png`, target: "_blank" }, el("div", { class: "placeholder" }, "drawing…")),
      el("figcaption", {}, name))));
  }
  state.figuresPending = state.figures.length;
  for (const name of state.figures) {
    const drawing = new Image();
    drawing.alt = name;
    const done = () => { if (state.selected === selected) state.figuresPending -= 1; };
    drawing.onload = () => {
      if (state.selected === selected) container.querySelector(`figure[data-name="${name}"] a`).replaceChildren(drawing);
      done();
    };
    drawing.onerror = done;
    drawing.src = `/experiments/${id}/figures/${name}.png?at=${now}`;
  }
}

// A design's URL: its episode (gif) or a still of its last frame (png; of its row of that phase).
function designURL(row, format, phase) {
  const design = `${encodeURIComponent(row.run_id)}/${row.design_id}.${format}${phase ? `?phase=${phase}` : ""}`;
  return `/experiments/${encodeURIComponent(state.selected)}/designs/${design}`;
}

function designCaption(row) {
  return `${row.configuration}: ${row.run_id} design ${row.design_id} (${row.phase}), fitness ${number(row.fitness)}, complexity ${row.complexity}`;
}

// An image that replaces the placeholder (or the image) in ``link`` once it has loaded, or says it failed.
function loadInto(link, url, alt, done) {
  const selected = state.selected;
  const image = new Image();
  image.alt = alt;
  image.onload = () => { if (state.selected === selected) link.replaceChildren(image); done(); };
  image.onerror = () => {
    if (state.selected === selected) link.replaceChildren(el("div", { class: "placeholder" }, "could not be drawn (see the link)"));
    done();
  };
  link.href = url;
  image.src = url;
}

// Each configuration's best design as an animation. Drawing one replays its episode in a child
// process of the coordinator, so a stopped experiment's are asked for once its stream has
// replayed every evaluation, and while one runs a configuration's design is asked for again
// only when its best changed, at most every 30 s, and not while others are being drawn.
function refreshDesigns() {
  if (!state.selected || state.designsPending) return;
  if (state.selectedStatus !== "running" && !state.stopped) return;
  const designKey = (row) => `${row.run_id}/${row.design_id}`;
  const changed = [...state.bests.entries()].sort().filter(([c, row]) => state.designsShown.get(c) !== designKey(row));
  if (!changed.length) return;
  const now = Date.now();
  if (state.selectedStatus === "running" && state.designsAt && now - state.designsAt < FIGURE_REFRESH_MS) return;
  state.designsAt = now;
  state.designsPending = changed.length;
  const selected = state.selected;
  const done = () => { if (state.selected === selected) state.designsPending -= 1; };
  const container = document.getElementById("designs");
  for (const [configuration, row] of changed) {
    state.designsShown.set(configuration, designKey(row));
    let figure = container.querySelector(`figure[data-configuration="${CSS.escape(configuration)}"]`);
    if (!figure) {
      figure = el("figure", { "data-configuration": configuration },
        el("a", { target: "_blank" }, el("div", { class: "placeholder" }, "drawing…")), el("figcaption"));
      container.append(figure);
    }
    figure.querySelector("figcaption").textContent = designCaption(row);
    loadInto(figure.querySelector("a"), designURL(row, "gif"), configuration, done);
  }
}

// A still of the design of a row of the latest evaluations (its row of that phase).
function showStill(row) {
  const figure = document.getElementById("still");
  figure.hidden = false;
  const link = figure.querySelector("a");
  link.replaceChildren(el("div", { class: "placeholder" }, "drawing…"));
  figure.querySelector("figcaption").textContent = designCaption(row);
  loadInto(link, designURL(row, "png", row.phase), `${row.run_id} design ${row.design_id}`, () => {});
  state.still = row.task_id;
  for (const tr of document.querySelectorAll("#latest tbody tr")) tr.classList.toggle("selected", tr.dataset.task === row.task_id);
}

// Rows are replaced as evaluations come in: a press on one picks it (a click could end on its successor).
document.querySelector("#latest tbody").addEventListener("pointerdown", (event) => {
  const tr = event.target.closest("tr");
  const row = tr && state.latest.find((r) => r.task_id === tr.dataset.task);
  if (event.button === 0 && row) showStill(row);
});

function renderLatest() {
  document.querySelector("#latest tbody").replaceChildren(...state.latest.map((r) => el("tr", { "data-task": r.task_id, title: "a still of this design", class: r.task_id === state.still ? "selected" : "" },
    el("td", {}, r.run_id),
    el("td", {}, r.phase),
    el("td", { class: "num" }, r.design_id),
    el("td", { class: "num" }, r.complexity),
    el("td", { class: "num" }, number(r.fitness)),
    el("td", { class: "num" }, count(r.steps)))));
}

// Each run's quality is a step function of steps; a configuration's curve is
// the mean over the runs that have a value at x, its band their min and max.
function curves() {
  const xs = Array.from({ length: GRID_POINTS + 1 }, (_, i) => (state.totalSteps * i) / GRID_POINTS);
  const byConfiguration = new Map();
  for (const run of state.runs.values()) {
    if (!byConfiguration.has(run.configuration)) byConfiguration.set(run.configuration, []);
    const points = [...run.points].sort((a, b) => a[0] - b[0]);
    let i = -1;
    byConfiguration.get(run.configuration).push(xs.map((x) => {
      while (i + 1 < points.length && points[i + 1][0] <= x) i += 1;
      return i >= 0 && x <= run.upTo ? points[i][1] : null;
    }));
  }
  const series = [];
  for (const [configuration, runs] of [...byConfiguration.entries()].sort()) {
    const mean = [], lo = [], hi = [];
    xs.forEach((_, j) => {
      const values = runs.map((r) => r[j]).filter((v) => v !== null);
      mean.push(values.length ? values.reduce((a, b) => a + b, 0) / values.length : null);
      lo.push(values.length ? Math.min(...values) : null);
      hi.push(values.length ? Math.max(...values) : null);
    });
    series.push({ configuration, mean, lo, hi });
  }
  return { xs, series };
}

// Each configuration is three uPlot series: its mean (1 + 3k), and the min and max its band
// spans. uPlot's legend would list all three, so the page draws its own: one entry per
// configuration, in its mean line's colour.
const SERIES_PER_CONFIGURATION = 3;

function colour(k) {
  return COLOURS[k % COLOURS.length];
}

function drawCurves() {
  const container = document.getElementById("chart");
  const { xs, series } = curves();
  const key = series.map((s) => s.configuration).join("|");
  const data = [xs];
  for (const s of series) data.push(s.mean, s.lo, s.hi);
  if (!state.plot || state.plotConfigurations !== key) {
    if (state.plot) state.plot.destroy();
    container.replaceChildren();
    state.plot = new uPlot(chartOptions(series, container), data, container);
    state.plotConfigurations = key;
    renderLegend(series);
  } else {
    state.plot.setData(data);
  }
  const entries = document.getElementById("legend").children;
  series.forEach((s, k) => { entries[k].dataset.points = String(s.mean.filter((v) => v !== null).length); });
}

function chartOptions(series, container) {
  const options = {
    width: Math.max(container.clientWidth - 16, 300),
    height: 320,
    scales: { x: { time: false } },
    axes: [{ label: "steps (search + retraining)" }, { label: "best fitness so far" }],
    series: [{ label: "steps" }],
    bands: [],
    legend: { show: false },
    // on hover, a point on each mean line; none on the bands' edges
    cursor: { points: { show: (u, i) => ((i - 1) % SERIES_PER_CONFIGURATION === 0 ? document.createElement("div") : null) } },
  };
  series.forEach((s, k) => {
    const show = !state.hidden.has(s.configuration);
    const base = 1 + SERIES_PER_CONFIGURATION * k;
    options.series.push(
      { label: s.configuration, stroke: colour(k), width: 2, points: { show: false }, show },
      { label: `${s.configuration} min`, stroke: colour(k) + "55", width: 1, points: { show: false }, show },
      { label: `${s.configuration} max`, stroke: colour(k) + "55", width: 1, points: { show: false }, show });
    options.bands.push({ series: [base + 2, base + 1], fill: colour(k) + "22" });
  });
  return options;
}

// A click on an entry hides its configuration (line and band), another shows it again.
function renderLegend(series) {
  document.getElementById("legend").replaceChildren(...series.map((s, k) => {
    const entry = el("button", { type: "button", title: "show or hide this configuration", "aria-pressed": String(!state.hidden.has(s.configuration)) },
      el("span", { class: "swatch", style: `background: ${colour(k)}` }), s.configuration);
    entry.addEventListener("click", () => {
      const show = state.hidden.has(s.configuration);
      if (show) state.hidden.delete(s.configuration);
      else state.hidden.add(s.configuration);
      entry.setAttribute("aria-pressed", String(show));
      for (let i = 1; i <= SERIES_PER_CONFIGURATION; i++) state.plot.setSeries(SERIES_PER_CONFIGURATION * k + i, { show });
    });
    return entry;
  }));
}

window.addEventListener("resize", () => {
  if (state.plot) state.plot.setSize({ width: Math.max(document.getElementById("chart").clientWidth - 16, 300), height: 320 });
});

poll();
