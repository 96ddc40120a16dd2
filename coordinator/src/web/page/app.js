// The tilefarm monitor: the farm's jobs, workers and the selected job's image filling in, live.
//
// Everything comes from this coordinator's /api (README "The web monitor"). The token is kept in sessionStorage
// (this tab only) and sent as an Authorization header; the event stream is read with fetch for the same reason
// (EventSource cannot send headers, and a token in a URL ends up in logs). Nothing the API returns is ever
// parsed as HTML: labels, names and errors are set as text.
"use strict";

const TOKEN_KEY = "tilefarm-token";
const PAGE_JOBS = 50;
// How often the lists are reloaded at most, and the selected job's tiles (leases) while it runs.
const REFRESH_MS = 1000;
// Preview requests in flight at once, and tiles merged into one request's rectangle.
const PREVIEW_CONCURRENCY = 4;
const RECONNECT_MS = 1000;

const $ = (id) => document.getElementById(id);
const state = {
  token: sessionStorage.getItem(TOKEN_KEY),
  instance: null,
  pageAfter: [0],        // the `after` of each page visited, for "First"
  nextAfter: null,
  jobs: new Map(),       // id -> job, of the page shown
  selected: null,        // the selected job's id
  job: null,             // the selected job, as last loaded
  done: null,            // Uint8Array, one per tile: done
  leased: new Map(),     // tile -> worker
  filled: 0,
  dirty: new Set(),      // tiles whose preview pixels are to be fetched
  inFlight: 0,
  refreshQueued: false,
  lastRefresh: 0,
  stream: null,          // the event stream's AbortController
  workers: new Map(),
};

class Unauthorized extends Error {}

async function api(path, options = {}) {
  const headers = Object.assign({}, options.headers || {});
  if (state.token) headers["Authorization"] = "Bearer " + state.token;
  const response = await fetch("/api" + path, Object.assign({}, options, { headers, cache: "no-store" }));
  if (response.status === 401) throw new Unauthorized();
  return response;
}

async function apiJson(path, options) {
  const response = await api(path, options);
  const body = await response.json().catch(() => ({}));
  if (!response.ok) throw new Error(body.error || response.statusText);
  return body;
}

function showLogin(message) {
  $("monitor").hidden = true;
  $("login").hidden = false;
  $("forget-token").hidden = true;
  const error = $("token-error");
  error.textContent = message || "";
  error.hidden = !message;
  $("token-input").focus();
}

async function login(token) {
  state.token = token;
  try {
    const farm = await apiJson("/farm");
    sessionStorage.setItem(TOKEN_KEY, token);
    state.instance = farm.instance;
    showFarm(farm);
    $("login").hidden = true;
    $("monitor").hidden = false;
    $("forget-token").hidden = false;
    await refresh();
    connect();
  } catch (error) {
    sessionStorage.removeItem(TOKEN_KEY);
    state.token = null;
    if (error instanceof Unauthorized) showLogin(token ? "The coordinator refused this token." : "");
    else showLogin("The coordinator cannot be reached: " + error.message);
  }
}

function showFarm(farm) {
  $("farm-info").textContent = `instance ${farm.instance} · renderer ${farm.version} · ${farm.workers} workers` +
    (farm.jobs_survive_restart ? " · jobs survive a restart" : " · jobs are lost on a restart") +
    (farm.store_unwritable ? " · store unwritable: " + farm.store_unwritable : "");
}

function setConnection(kind, text) {
  const element = $("connection");
  element.dataset.state = kind;
  element.textContent = text;
}

// --- the event stream -----------------------------------------------------------------------------------------

function connect() {
  if (state.stream) state.stream.abort();
  const controller = new AbortController();
  state.stream = controller;
  const job = state.selected ? "?job=" + state.selected : "";
  readStream("/events" + job, controller).catch((error) => {
    if (controller.signal.aborted) return;
    if (error instanceof Unauthorized) { showLogin("The coordinator refused the token."); return; }
    setConnection("reconnecting", "disconnected, reconnecting…");
    setTimeout(() => { if (state.stream === controller) connect(); }, RECONNECT_MS);
  });
}

async function readStream(path, controller) {
  const response = await api(path, { signal: controller.signal });
  if (!response.ok || !response.body) throw new Error("event stream refused: " + response.status);
  const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = "";
  for (;;) {
    const { value, done } = await reader.read();
    if (done) throw new Error("the event stream ended");
    buffer += value;
    let end;
    while ((end = buffer.indexOf("\n\n")) >= 0) {
      const block = buffer.slice(0, end);
      buffer = buffer.slice(end + 2);
      let event = "message", data = "";
      for (const line of block.split("\n")) {
        if (line.startsWith("event:")) event = line.slice(6).trim();
        else if (line.startsWith("data:")) data += line.slice(5).trim();
      }
      if (block.startsWith(":")) continue;
      onEvent(event, data ? JSON.parse(data) : {});
    }
  }
}

function onEvent(event, data) {
  if (event === "hello") {
    const restarted = state.instance !== null && data.instance !== state.instance;
    const wasDown = $("connection").dataset.state === "reconnecting";
    state.instance = data.instance;
    if (restarted) setConnection("restarted", "coordinator restarted (a new instance: earlier jobs are gone)");
    else if (wasDown) setConnection("connected", "reconnected");
    else setConnection("connected", "connected");
    queueRefresh(true);
  } else if (event === "tiles") {
    if (data.job !== state.selected || !state.done) return;
    for (const [tile, worker] of data.tiles) {
      if (tile < state.done.length && !state.done[tile]) { state.done[tile] = 1; state.filled++; }
      state.leased.delete(tile);
      state.dirty.add(tile);
      void worker;
    }
    showFilled();
    drawGrid();
    pumpPreview();
  } else if (event === "changed" || event === "lagged") {
    queueRefresh(event === "lagged");
  }
}

// --- lists ----------------------------------------------------------------------------------------------------

function queueRefresh(now) {
  if (state.refreshQueued) return;
  state.refreshQueued = true;
  const wait = now ? 0 : Math.max(0, state.lastRefresh + REFRESH_MS - Date.now());
  setTimeout(() => { state.refreshQueued = false; refresh().catch(onError); }, wait);
}

function onError(error) {
  if (error instanceof Unauthorized) showLogin("The coordinator refused the token.");
  else $("action-message").textContent = error.message;
}

async function refresh() {
  state.lastRefresh = Date.now();
  const after = state.pageAfter[state.pageAfter.length - 1];
  const [farm, page, workers] = await Promise.all([
    apiJson("/farm"), apiJson(`/jobs?after=${after}&limit=${PAGE_JOBS}`), apiJson("/workers"),
  ]);
  showFarm(farm);
  showJobs(page);
  showWorkers(workers.workers);
  if (state.selected !== null) await loadJob(false);
}

function cell(row, text, className) {
  const td = row.insertCell();
  td.textContent = text;
  if (className) td.className = className;
  return td;
}

function jobStateName(job) {
  return job.paused && (job.state === "queued" || job.state === "running") ? "paused" : job.state;
}

function showJobs(page) {
  const body = $("jobs").tBodies[0];
  body.replaceChildren();
  state.jobs.clear();
  for (const job of page.jobs) {
    state.jobs.set(job.id, job);
    const row = body.insertRow();
    row.dataset.job = job.id;
    if (job.id === state.selected) row.classList.add("selected");
    cell(row, job.id);
    const stateCell = cell(row, jobStateName(job), "state");
    stateCell.dataset.state = jobStateName(job);
    cell(row, job.priority);
    cell(row, `${job.tiles_done}/${job.tiles_total}`);
    cell(row, job.label);
    cell(row, job.submitter);
    row.addEventListener("click", () => select(job.id));
  }
  state.nextAfter = page.next_after;
  $("page-next").disabled = page.next_after === null;
  $("page-first").disabled = state.pageAfter.length === 1;
  $("page-info").textContent = `page ${state.pageAfter.length}` + (page.jobs.length ? "" : " (no jobs)");
}

function showWorkers(workers) {
  const body = $("workers").tBodies[0];
  body.replaceChildren();
  state.workers.clear();
  for (const worker of workers) {
    state.workers.set(worker.id, worker);
    const row = body.insertRow();
    row.dataset.worker = worker.id;
    cell(row, worker.id);
    cell(row, worker.name);
    cell(row, worker.address);
    cell(row, worker.threads);
    const stateCell = cell(row, worker.state, "state");
    stateCell.dataset.state = worker.state;
    cell(row, worker.leases);
    cell(row, worker.tiles_last_minute);
    cell(row, worker.mrays_per_s.toFixed(2));
    cell(row, worker.blocked_jobs.join(", "));
    cell(row, worker.scenes.join(", "), "wrap");
  }
}

// --- the selected job -----------------------------------------------------------------------------------------

async function select(id) {
  state.selected = id;
  state.job = null;
  state.done = null;
  state.dirty.clear();
  for (const row of $("jobs").tBodies[0].rows) row.classList.toggle("selected", Number(row.dataset.job) === id);
  $("job-panel").hidden = false;
  $("action-message").textContent = "";
  connect();
  await loadJob(true).catch(onError);
}

function seconds(value) {
  if (value === null || value === undefined) return "–";
  if (value < 60) return value.toFixed(1) + " s";
  if (value < 3600) return (value / 60).toFixed(1) + " min";
  return (value / 3600).toFixed(2) + " h";
}

async function loadJob(fresh) {
  const id = state.selected;
  let job;
  try {
    job = await apiJson(`/jobs/${id}`);
  } catch (error) {
    if (error instanceof Unauthorized) throw error;
    $("job-state").textContent = "gone";
    $("job-facts").replaceChildren();
    $("action-message").textContent = `job ${id}: ${error.message}`;
    return;
  }
  if (id !== state.selected) return;
  const previous = state.job;
  state.job = job;
  showJob(job);
  const finishedNow = previous && !isFinished(previous) && isFinished(job);
  if (fresh || !state.done || finishedNow) {
    await loadTiles(job);
    await loadWholePreview(job);
  } else if (!isFinished(job)) {
    await loadTiles(job);
  }
  drawPlot(job.history || []);
}

// The pixels that reached each level, as farm render and farm jobs say it: "0: 91.2%, 1: 3.0%".
function describeLevels(levels) {
  const total = Math.max(1, levels.reduce((sum, count) => sum + count, 0));
  return levels.map((count, level) => `${level}: ${(100 * count / total).toFixed(1)}%`).join(", ");
}

function isFinished(job) {
  return job.state === "done" || job.state === "failed" || job.state === "cancelled";
}

function showJob(job) {
  $("job-id").textContent = job.id;
  $("job-state").textContent = jobStateName(job);
  $("job-state").dataset.state = jobStateName(job);
  if (document.activeElement !== $("priority-input")) $("priority-input").value = job.priority;
  const submitted = new Date(Date.now() - job.queued_s * 1000);
  const facts = [
    ["Scene", `${job.scene.name || job.label}` + (job.scene.triangles ? ` · ${job.scene.triangles} triangles` : "")],
    ["Label", job.label],
    ["Submitted", `${submitted.toLocaleString()} by ${job.submitter || "unknown"}`],
    ["Settings", `${job.width}×${job.height}, ${job.sampling || job.spp + " spp"}, depth ${job.max_depth}, tiles of ${job.tile_size}, ${job.format}`],
    ["Progress", `${job.tiles_done} of ${job.tiles_total} tiles · ${job.workers_active} workers · ${(job.rays / 1e6).toFixed(2)} Mrays`],
    ["Elapsed", `${seconds(job.running_s)} rendering (${seconds(job.queued_s)} since submitted)`],
    ["Time left", isFinished(job) ? "–" : seconds(job.eta_s)],
  ];
  // Where an adaptive job's rays went: the grid's are its spp, said in the settings already.
  if (job.levels.length && job.rays_per_pixel !== null) {
    facts.push(["Samples", `${job.rays_per_pixel.toFixed(2)} rays a pixel · levels ${describeLevels(job.levels)}`]);
  }
  if (job.scene.warnings.length) facts.push(["Warnings", job.scene.warnings.join("; ")]);
  if (job.error) facts.push(["Error", job.error]);
  const list = $("job-facts");
  list.replaceChildren();
  for (const [name, value] of facts) {
    const dt = document.createElement("dt");
    dt.textContent = name;
    const dd = document.createElement("dd");
    dd.textContent = value;
    if (name === "Error") dd.className = "error";
    list.append(dt, dd);
  }
  const running = !isFinished(job);
  $("cancel").disabled = !running;
  $("pause").disabled = !running || job.paused;
  $("resume").disabled = !running || !job.paused;
  $("priority-set").disabled = !running;
  $("download").disabled = job.state !== "done";
  $("delete").disabled = running;
}

async function loadTiles(job) {
  const tiles = await apiJson(`/jobs/${job.id}/tiles`);
  if (job.id !== state.selected) return;
  state.grid = tiles;
  const count = tiles.columns * tiles.rows;
  const done = new Uint8Array(count);
  let filled = 0;
  if (tiles.done !== null) {
    for (let index = 0; index < count; index++) {
      const byte = parseInt(tiles.done.substr((index >> 3) * 2, 2), 16);
      if (byte & (1 << (index & 7))) { done[index] = 1; filled++; }
    }
  }
  // Tiles that arrived by event since keep their mark.
  if (state.done && state.done.length === count) {
    for (let index = 0; index < count; index++) {
      if (state.done[index] && !done[index]) { done[index] = 1; filled++; }
    }
  }
  state.done = done;
  state.filled = filled;
  state.leased = new Map(tiles.leased);
  $("tiles-total").textContent = count;
  $("preview-note").textContent = tiles.done === null ? "(too many tiles to draw the grid)" : "";
  showFilled();
  drawGrid();
}

function showFilled() {
  $("filled").textContent = state.filled;
}

// The whole preview, in bands within the coordinator's bound on the pixels one request may read.
async function loadWholePreview(job) {
  const preview = job.preview;
  const canvas = $("preview");
  if (canvas.width !== preview.width || canvas.height !== preview.height) {
    canvas.width = preview.width;
    canvas.height = preview.height;
    sizeGrid(preview);
  }
  const rowsPerBand = Math.max(1, Math.floor(preview.max_region_image_pixels / (job.width * preview.factor * preview.factor)));
  for (let y = 0; y < preview.height; y += rowsPerBand) {
    await fetchRegion(job.id, 0, y, preview.width, Math.min(rowsPerBand, preview.height - y));
  }
  state.dirty.clear();
}

function sizeGrid(preview) {
  const grid = $("grid");
  // The grid is drawn at least 640 px wide so the worker labels stay legible over a small preview.
  const scale = Math.max(1, Math.floor(640 / Math.max(1, preview.width)));
  grid.width = preview.width * scale;
  grid.height = preview.height * scale;
  const width = Math.min(640, preview.width * scale) + "px";
  $("preview").style.width = width;
  grid.style.width = width;
}

async function fetchRegion(id, x, y, w, h) {
  const response = await api(`/jobs/${id}/preview?x=${x}&y=${y}&w=${w}&h=${h}`);
  if (!response.ok) {
    const body = await response.json().catch(() => ({}));
    // 409: the job is being encoded; its whole preview comes when it is done.
    if (response.status !== 409) $("preview-note").textContent = body.error || "";
    return;
  }
  const width = Number(response.headers.get("x-preview-width"));
  const height = Number(response.headers.get("x-preview-height"));
  const bytes = new Uint8ClampedArray(await response.arrayBuffer());
  if (id !== state.selected || bytes.length !== width * height * 4 || width === 0) return;
  $("preview").getContext("2d").putImageData(new ImageData(bytes, width, height), x, y);
}

// Fetches the preview pixels of the tiles that arrived, a few requests at a time.
function pumpPreview() {
  const job = state.job;
  if (!job || !state.grid) return;
  while (state.inFlight < PREVIEW_CONCURRENCY && state.dirty.size) {
    const tile = state.dirty.values().next().value;
    state.dirty.delete(tile);
    const size = state.grid.tile_size, factor = job.preview.factor;
    const column = tile % state.grid.columns, row = Math.floor(tile / state.grid.columns);
    const x0 = Math.floor(column * size / factor), y0 = Math.floor(row * size / factor);
    const x1 = Math.ceil(Math.min(job.width, (column + 1) * size) / factor);
    const y1 = Math.ceil(Math.min(job.height, (row + 1) * size) / factor);
    state.inFlight++;
    fetchRegion(job.id, x0, y0, x1 - x0, y1 - y0)
      .catch(onError)
      .finally(() => { state.inFlight--; pumpPreview(); });
  }
}

// Unfinished tiles as a grid; leased ones marked with their worker.
function drawGrid() {
  const grid = $("grid"), job = state.job, tiles = state.grid;
  const context = grid.getContext("2d");
  context.clearRect(0, 0, grid.width, grid.height);
  if (!job || !tiles || !state.done || tiles.done === null || job.width === 0) return;
  const scale = grid.width / job.width;
  context.lineWidth = 1;
  context.font = `${Math.max(9, Math.min(14, tiles.tile_size * scale / 3))}px system-ui, sans-serif`;
  for (let index = 0; index < state.done.length; index++) {
    if (state.done[index]) continue;
    const column = index % tiles.columns, row = Math.floor(index / tiles.columns);
    const x = column * tiles.tile_size * scale, y = row * tiles.tile_size * scale;
    const w = Math.min(tiles.tile_size, job.width - column * tiles.tile_size) * scale;
    const h = Math.min(tiles.tile_size, job.height - row * tiles.tile_size) * scale;
    const worker = state.leased.get(index);
    if (worker !== undefined) {
      context.fillStyle = "rgba(58, 123, 213, 0.35)";
      context.fillRect(x, y, w, h);
      context.fillStyle = "#fff";
      context.fillText("#" + worker, x + 2, y + 12);
    }
    context.strokeStyle = "rgba(128, 128, 128, 0.6)";
    context.strokeRect(x + 0.5, y + 0.5, w - 1, h - 1);
  }
}

// Tiles/s and Mrays/s between successive samples of the job's counters.
function drawPlot(history) {
  const canvas = $("plot"), context = canvas.getContext("2d");
  context.clearRect(0, 0, canvas.width, canvas.height);
  const rates = [];
  for (let index = 1; index < history.length; index++) {
    const [t0, tiles0, rays0] = history[index - 1], [t1, tiles1, rays1] = history[index];
    const dt = t1 - t0;
    if (dt > 0) rates.push([t1, (tiles1 - tiles0) / dt, (rays1 - rays0) / dt / 1e6]);
  }
  if (rates.length === 0) return;
  const start = history[0][0], span = Math.max(1, rates[rates.length - 1][0] - start);
  const line = (pick, color) => {
    const top = Math.max(1e-9, ...rates.map(pick));
    context.strokeStyle = color;
    context.beginPath();
    rates.forEach((rate, index) => {
      const x = (rate[0] - start) / span * (canvas.width - 4) + 2;
      const y = canvas.height - 4 - pick(rate) / top * (canvas.height - 20);
      if (index === 0) context.moveTo(x, y); else context.lineTo(x, y);
    });
    context.stroke();
    context.fillStyle = color;
    return top;
  };
  const topTiles = line((rate) => rate[1], "#3a7bd5");
  const topRays = line((rate) => rate[2], "#e67e22");
  context.fillStyle = "#888";
  context.fillText(`max ${topTiles.toFixed(1)} tiles/s, ${topRays.toFixed(2)} Mrays/s over ${span.toFixed(0)} s`, 4, 12);
}

// --- actions --------------------------------------------------------------------------------------------------

async function act(path, method, message) {
  const id = state.selected;
  try {
    await apiJson(`/jobs/${id}${path}`, { method });
    $("action-message").textContent = message;
  } catch (error) {
    onError(error);
  }
  queueRefresh(true);
}

async function download() {
  const id = state.selected;
  const response = await api(`/jobs/${id}/image`);
  if (!response.ok) { $("action-message").textContent = "no image: " + response.status; return; }
  const url = URL.createObjectURL(await response.blob());
  const link = document.createElement("a");
  link.href = url;
  link.download = `job-${id}.${state.job && state.job.format === "exr" ? "exr" : "png"}`;
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}

function start() {
  $("token-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const token = $("token-input").value;
    $("token-input").value = "";
    login(token);
  });
  $("forget-token").addEventListener("click", () => {
    sessionStorage.removeItem(TOKEN_KEY);
    state.token = null;
    if (state.stream) state.stream.abort();
    showLogin("");
  });
  $("cancel").addEventListener("click", () => act("/cancel", "POST", "cancelled"));
  $("pause").addEventListener("click", () => act("/pause", "POST", "paused"));
  $("resume").addEventListener("click", () => act("/resume", "POST", "resumed"));
  $("priority-set").addEventListener("click", () => {
    const value = Number.parseInt($("priority-input").value, 10);
    if (Number.isNaN(value)) { $("action-message").textContent = "the priority is a whole number"; return; }
    act(`/priority?value=${value}`, "POST", `priority ${value}`);
  });
  $("delete").addEventListener("click", () => act("", "DELETE", "deleted"));
  $("download").addEventListener("click", () => download().catch(onError));
  $("page-next").addEventListener("click", () => {
    if (state.nextAfter === null) return;
    state.pageAfter.push(state.nextAfter);
    queueRefresh(true);
  });
  $("page-first").addEventListener("click", () => { state.pageAfter = [0]; queueRefresh(true); });
  // A coordinator without a token lets every call in: try without one first.
  login(state.token || "").catch(() => showLogin(""));
}

start();
