// stripescan operator UI: wires the part chooser, run setup, live view, 3D view,
// history and compare views to the workstation's API (docs/api.md).

import { ACTIVE, api, config, el, fmt, hideMessage, loadConfig, showError, showMessage, viewerWsUrl } from "./api.js";
import { CalibrationView } from "./calibration.js";
import { CompareView } from "./compare.js";
import { HistoryView } from "./history.js";
import { FrameSlider, ImportPanel } from "./imports.js";
import { JobTrends } from "./jobtrends.js";
import { InspectView } from "./measure.js";
import { LiveView, runName } from "./live.js";
import { PartUpload, PartsPanel } from "./parts.js";
import { Profiler } from "./profiler.js";
import { RecipesPanel } from "./recipes.js";
import { RunStore } from "./runstore.js";
import { FormError, SetupForm } from "./setup.js";
import { RunSummary } from "./summary.js";
import { takeTokenFromUrl } from "./token.js";
import { ViewerGuard } from "./viewerguard.js";
import { ViewerSwitch } from "./viewerswitch.js";

const HEALTH_MS = 2000;
const VIEWER_SHOW_PATH = "/api/viewer/show";

const state = {
  tab: "scan",
  health: null,
  offline: false,
  viewerSrc: null,
  aborting: null,
  following: false, // a lookup of the rig's active run is in flight
};

// ---------------------------------------------------------------------------- tabs

function switchTab(name) {
  state.tab = name;
  for (const b of document.querySelectorAll(".tabs [data-tab]")) {
    b.setAttribute("aria-selected", String(b.dataset.tab === name));
  }
  for (const v of ["scan", "history", "compare", "calibration", "inspect"]) {
    document.getElementById(`view-${v}`).hidden = v !== name;
  }
  if (name === "history") {
    history_.refresh();
    jobTrends.refresh();
  }
  if (name === "compare" && compare.stale) compare.refresh();
  if (name === "calibration") calibration.refresh();
  if (name === "inspect") inspect.refresh();
}

for (const b of document.querySelectorAll(".tabs [data-tab]")) {
  b.addEventListener("click", () => switchTab(b.dataset.tab));
}
document.querySelector(".banner-close").addEventListener("click", hideMessage);

// ---------------------------------------------------------------------------- views

// The one store of runs (runstore.js): the live view, History and Compare read it.
const runs = new RunStore();

const summary = new RunSummary(document.getElementById("run-bar"));

const live = new LiveView({
  onChange: (scan) => {
    runs.put(scan, "live");
    updateButtons();
    profiler?.setScan(scan);
    frameSlider?.setScan(scan);
    notePartShown();
  },
  onPreview: (msg) => profiler?.onPreview(msg),
  onFrames: (scan, progress) => runs.progress(scan.id, progress),
  onEnd: (scan) => {
    runs.put(scan, "ended");
    summary.ended(scan);
    if (scan.status === "failed") showMessage(`Run ${runName(scan)} failed: ${scan.error ?? "no reason given"}`, "error");
    else if (scan.status === "aborted") showMessage(`Run ${runName(scan)} aborted${scan.error ? `: ${scan.error}` : ""}`, "info");
    else if (scan.status === "interrupted") showMessage(`Run ${runName(scan)} was interrupted${scan.error ? `: ${scan.error}` : ""}`, "error");
    pollHealth();
  },
});

// The live view follows its run's own websocket; an ended run it shows follows the store.
runs.subscribe((change) => {
  if (change.type === "run" && change.id === live.scanId && change.event !== "live") live.update(change.scan);
});

const profiler = new Profiler({ live });
const frameSlider = new FrameSlider({ live });
// The 3D view's iframe, made only while its switch is on, and paused whenever it holds
// the page's main thread back (viewerguard.js, viewerswitch.js).
const viewerGuard = new ViewerGuard(document.getElementById("viewer-box"), {
  frameIndex: () => ({ scanId: live.scanId, index: live.lastFrame?.index ?? null }),
  watch: () => live.active, // a run's live view: a pause then ends with the run
  drawn: () => Number(document.getElementById("preview-canvas").dataset.frames) >= 1,
});
const viewerSwitch = new ViewerSwitch(document.getElementById("viewer-switch"), {
  onChange: () => { if (state.health) setViewer(state.health); },
});

const parts = new PartsPanel({
  list: document.getElementById("part-list"),
  details: document.getElementById("part-details"),
  onSelect: (part) => {
    setup.setPart(part);
    partUpload.partChanged(part);
    recipes.partChanged(part);
    notePartShown();
  },
});

/** Say under the part list when the Scan view shows a run of another part than the one
 * selected for the next scan (the sidebar is the next scan's setup, the view a run's). */
function notePartShown() {
  const note = document.getElementById("view-part-note");
  const shown = live.scan?.part;
  const chosen = parts.selected?.name;
  note.hidden = !shown || !chosen || shown === chosen;
  note.textContent = note.hidden ? "" : `The Scan view shows a run of ${shown}; the setup below is for ${chosen}.`;
}

/** On a fresh page with nothing to follow, show the latest run (its last frame, traces
 * and 3D result) rather than "no scan yet" beside a 3D view that holds old runs. */
async function showLatestRun() {
  if (live.scanId) return;
  try {
    await runs.ready; // the feed's snapshot (or the fallback's poll)
    const latest = runs.list()[0];
    if (!latest || live.scanId) return;
    live.attach(latest);
    if (viewer3d.available && !ACTIVE.has(latest.status) && latest.points > 0) {
      await viewer3d.show([latest.id], "overlay");
    }
  } catch (err) {
    showError("Loading the latest run failed", err);
  }
}

const setup = new SetupForm(document.getElementById("setup-form"), { onSubmit: startScan });
const recipes = new RecipesPanel({ setup, parts });
const partUpload = new PartUpload({
  panel: parts, form: document.getElementById("part-upload-form"),
  deleteButton: document.getElementById("part-delete"),
  onChange: () => history_.setParts(parts.parts),
});

// Before anything can call it: switchTab, the live view's end and History use it.
const compare = new CompareView({ store: runs });

const history_ = new HistoryView({
  store: runs,
  onCompare: (ids, note = "") => {
    compare.show(ids, note);
    switchTab("compare");
  },
  onOpen: (scan) => {
    live.attach(runs.get(scan.id) ?? scan);
    switchTab("scan");
    if (viewer3d.available) {
      viewer3d.show([scan.id], "overlay").catch((err) => showError("Showing the run in the 3D view failed", err));
    }
  },
});

// History's "Import a recording": the new run is listed and selected.
const importPanel = new ImportPanel({
  form: document.getElementById("import-form"),
  onImported: (scan) => runs.put(scan, "imported"),
});

const calibration = new CalibrationView({ line: document.getElementById("calibration-line") });
const inspect = new InspectView();
const jobTrends = new JobTrends();

// The 3D view's own layouts (overlay / side by side of chosen runs) need the workstation's
// POST /api/viewer/show; the UI offers them only where the OpenAPI schema lists it.
const viewer3d = {
  available: false,
  async show(ids, layout) {
    const res = await api.post(VIEWER_SHOW_PATH, { ids, layout });
    const missing = res?.missing ?? [];
    if (missing.length) showMessage(`Not in the 3D view: ${missing.length} of ${ids.length} runs.`, "info");
  },
};

// ---------------------------------------------------------------------------- actions

const startBtn = document.getElementById("start");
const abortBtn = document.getElementById("abort");
const compareBtn = document.getElementById("compare-btn");

function updateButtons() {
  const stopping = live.active && (state.aborting === live.scanId || Boolean(live.scan?.abort_requested_at));
  abortBtn.disabled = !live.active || stopping;
  abortBtn.textContent = stopping ? "stopping…" : "Abort";
  abortBtn.title = live.active ? `abort ${runName(live.scan)}` : "no scan to abort";
  if (!live.active) state.aborting = null;
}

async function startScan(body) {
  startBtn.disabled = true;
  try {
    const scan = await api.post("/api/scans", body);
    runs.put(scan, "queued"); // History shows it now; the feed says the rest
    if (!live.active) {
      live.attach(scan);
    } else {
      showMessage(`Queued ${runName(scan)}: it starts when the rig is free.`, "info");
    }
    switchTab("scan");
  } catch (err) {
    showError("Starting the scan failed", err);
  } finally {
    startBtn.disabled = false;
  }
}

abortBtn.addEventListener("click", async () => {
  const id = live.scanId;
  if (!id || !live.active) return;
  state.aborting = id; // "stopping…" until the server's state says so or the run ends
  updateButtons();
  try {
    await api.post(`/api/scans/${encodeURIComponent(id)}/abort`);
  } catch (err) {
    state.aborting = null;
    if (err.status === 409 && String(err.detail ?? err.message).includes("too late")) {
      showMessage(`Abort of ${runName(live.scan)}: too late: acquisition had finished; the run ends when its surface is built.`, "info");
    } else {
      showError("Aborting the scan failed", err);
    }
    updateButtons();
  }
});

compareBtn.addEventListener("click", async () => {
  let body;
  try {
    body = setup.readCompare();
  } catch (err) {
    if (err instanceof FormError) {
      setup.showError(err);
      return;
    }
    throw err;
  }
  compareBtn.disabled = true;
  const label = compareBtn.textContent;
  compareBtn.textContent = "Finding Ta and Tb…";
  try {
    const res = await api.post("/api/compare", body);
    for (const s of res.scans) runs.put(s, "queued");
    const ids = res.scans.map((s) => s.id);
    const labels = (res.labels ?? []).length ? res.labels : ["Ta", "Tb", "adaptive"];
    const note = `${body.part}: Ta ${res.ta_ms.toFixed(3)} ms, Tb ${res.tb_ms.toFixed(3)} ms; `
      + labels.join(", ");
    await compare.show(ids, note);
    switchTab("compare");
    showMessage(`Queued ${ids.length} runs of ${body.part} (${labels.join(", ")}). `
      + "The comparison fills in as they finish.", "info");
    if (!live.active) live.attach(res.scans[0]);
  } catch (err) {
    showError("Starting the comparison failed", err);
  } finally {
    compareBtn.disabled = false;
    compareBtn.textContent = label;
  }
});

const setPointBtn = document.getElementById("setpoint-btn");
const setPointResult = document.getElementById("setpoint-result");
const setPointSweep = document.getElementById("setpoint-sweep");

/** The sweep behind a measured set point, the favourite row marked. */
function showSweep(res) {
  const favourite = res.rows.reduce(
    (best, r) => (Math.abs(r.asw_px - res.favourite_px) < Math.abs(best.asw_px - res.favourite_px) ? r : best),
    res.rows[0],
  );
  setPointSweep.querySelector("tbody").replaceChildren(
    ...res.rows.map((r) => el("tr", { class: r === favourite ? "favourite" : "" },
      el("td", {}, fmt(r.asw_px, 1)),
      el("td", {}, fmt(r.exposure_ms, 3)),
      el("td", {}, `${fmt(r.avr_px, 4)} ± ${fmt(r.avr_se_px, 4)}`),
      el("td", {}, `${Math.round(100 * r.saturated_fraction)} %`),
    )),
  );
  setPointSweep.hidden = false;
}

setPointBtn.addEventListener("click", async () => {
  if (!setup.part) {
    setup.showError(new FormError("part-list", "Choose a part first"));
    return;
  }
  const part = setup.part.name;
  setPointBtn.disabled = true;
  setPointResult.textContent = `measuring on ${part}…`;
  try {
    // The smoothness sweep: its rows are the table below (the API's default is the paper's method).
    const res = await api.post("/api/setpoint", { part, method: "smoothness" });
    if (setup.part?.name !== part) {
      // The operator chose another part meanwhile: this set point is not that part's.
      setPointResult.textContent = "";
      return;
    }
    setup.applySetPoint(res);
    showSweep(res);
    const defaults = config()?.defaults;
    const paper = defaults ? `; the sensor profile's: ${defaults.target_px}, ${defaults.band_px[0]}–${defaults.band_px[1]}` : "";
    setPointResult.textContent = `${part}: smoothest at ${res.favourite_px} px, band ` +
      `${res.band_px[0]}–${res.band_px[1]} px (${res.stages_mm.length} profiles${paper})`;
  } catch (err) {
    setPointResult.textContent = "";
    setPointSweep.hidden = true;
    showError("Measuring the set point failed", err);
  } finally {
    setPointBtn.disabled = false;
  }
});

// ---------------------------------------------------------------------------- health

function setRigStatus(kind, text) {
  const box = document.getElementById("rig-status");
  box.dataset.state = kind;
  box.querySelector(".rig-text").textContent = text;
}

/** The history database (a shared PostgreSQL) away: scans go on, their ends wait. */
function setHistoryStatus(health) {
  const box = document.getElementById("history-status");
  const away = health.history === "unreachable";
  box.hidden = !away && !health.unrecorded;
  if (box.hidden) return;
  const waiting = health.unrecorded ? ` · ${health.unrecorded} run end(s) not recorded yet` : "";
  box.textContent = away ? `history unreachable: scans go on${waiting}` : `history back${waiting}`;
  box.title = health.history_error ?? "";
}

function setViewer(health) {
  const missing = document.getElementById("viewer-missing");
  const off = document.getElementById("viewer-off");
  const open = document.getElementById("viewer-open");
  const label = document.getElementById("viewer-switch-label");
  if (health.viewer === false) {
    missing.hidden = false;
    off.hidden = true;
    label.hidden = true;
    open.hidden = true;
    viewerGuard.enable(false);
    document.getElementById("viewer-info").textContent = "";
    return;
  }
  // viser's client from this workstation, its websocket through /viewer (with the
  // token, if any): the viser server itself listens on the workstation's loopback only.
  const src = `/viewer/?websocket=${encodeURIComponent(viewerWsUrl())}`;
  open.href = src;
  if (viewerSwitch.on !== viewerGuard.enabled) viewerGuard.enable(viewerSwitch.on);
  if (state.viewerSrc !== src) {
    state.viewerSrc = src;
    viewerGuard.setSrc(src);
  }
  missing.hidden = true;
  label.hidden = false;
  off.hidden = viewerSwitch.on;
  off.title = viewerSwitch.reason;
  open.hidden = false;
  document.getElementById("viewer-info").textContent = viewerSwitch.on ? "viser" : "";
}

async function pollHealth() {
  let health;
  try {
    health = await api.get("/api/health");
  } catch (err) {
    if (!state.offline) {
      state.offline = true;
      setRigStatus("offline", "workstation not reachable");
      showError("Lost the connection to the workstation", err);
    }
    return;
  }
  if (state.offline) {
    state.offline = false;
    hideMessage();
  }
  state.health = health;
  setViewer(health);
  const queued = health.queued ? ` · ${health.queued} queued` : "";
  if (health.scan_running) setRigStatus("scanning", `scanning${queued}`);
  else setRigStatus("idle", `rig idle${queued}`);
  document.getElementById("rig-status").title = `stripescan ${health.version}` + (health.station ? ` · station ${health.station}` : "");
  setHistoryStatus(health);
  if (history_.station !== (health.station ?? "")) {
    history_.station = health.station ?? ""; // another station's runs: no actions
    history_.render();
  }
  await followRig(health);
}

/** When the view shows no active run and the rig is busy, follow the rig's run. */
async function followRig(health) {
  if (live.active || state.following) return;
  let id = health.active_scan ?? null;
  state.following = true;
  try {
    // The store knows the runs while the feed is up; else the API is asked.
    const listed = async (status, query) => (runs.connected
      ? runs.list().filter((s) => s.status === status && (!health.station || s.station === health.station))
      : (await api.get(`/api/scans?status=${status}&${query}`)).data);
    if (!id && health.scan_running) id = (await listed("running", "limit=1"))[0]?.id ?? null;
    if (!id && health.queued) {
      const mine = health.station ? `&station=${encodeURIComponent(health.station)}` : "";
      const data = await listed("queued", `limit=500${mine}`);
      const oldest = data.reduce((a, b) => (a && a.created_at <= b.created_at ? a : b), null);
      id = oldest?.id ?? null;
    }
    if (!id || (id === live.scanId && live.active)) return;
    // Under load the health may be stale by now (the run ended meanwhile) and the view
    // given another run while this one is read (History's "view"): then nothing changes.
    const shown = live.scanId;
    const scan = await api.get(`/api/scans/${encodeURIComponent(id)}`);
    if (live.scanId === shown && !live.active && ACTIVE.has(scan.status)) live.attach(scan);
  } catch (err) {
    if (err.status !== 404) showError("Following the running scan failed", err);
  } finally {
    state.following = false;
  }
}

/** Whether the workstation offers POST /api/viewer/show (the 3D view's compare layouts). */
async function viewerShowRoute() {
  try {
    const schema = await api.get("/openapi.json");
    return Boolean(schema?.paths?.[VIEWER_SHOW_PATH]?.post);
  } catch {
    return false;
  }
}

// ---------------------------------------------------------------------------- start

async function main() {
  takeTokenFromUrl();
  runs.start(); // the runs feed, with the token if one was given
  try {
    const cfg = await loadConfig();
    setup.applyConfig(cfg);
    partUpload.applyConfig(cfg);
    live.refresh();
  } catch (err) {
    showError("Loading the workstation's defaults failed", err);
  }
  viewer3d.available = await viewerShowRoute();
  compare.setShow3d(viewer3d.available
    ? async (ids, layout) => {
        await viewer3d.show(ids, layout);
        switchTab("scan");
      }
    : null);
  updateButtons();
  await pollHealth();
  try {
    await parts.load();
    history_.setParts(parts.parts);
    recipes.restoreKept();
  } catch (err) {
    showError("Loading the parts failed", err);
  }
  setInterval(pollHealth, HEALTH_MS);
  calibration.refresh();
  await showLatestRun();
}

main();

// Exposed for people debugging at the console and for the browser tests.
window.stripescan = { live, setup, importPanel, frameSlider, recipes, history: history_, compare, runs, parts, state, ACTIVE, calibration, profiler, viewerGuard, viewerSwitch, summary };
