// History: every run the workstation keeps, read from the page's run store (runstore.js,
// fed by the runs feed), with its metrics, files, disk use, abort / delete / delete
// files, comparisons grouped, and a selection to compare.
//
// Rows are markup only (historyrows.js): one listener on the table takes every click and
// reads the run it acts on from the store by its id when it acts, never a run object a
// row was built from. Rows are kept by run id across redraws and only the cells whose
// markup changed are replaced, so a click on a row (a download, a button) is never lost.

import { api, el, showError, showMessage } from "./api.js";
import { fmtBytes, groupRow, grouped, patchRow, runRow } from "./historyrows.js";
import { runName } from "./names.js";

export { fmtBytes };

const PAGE = 200;
const FILTERS = [["filter-part", "part"], ["filter-status", "status"], ["filter-mode", "mode"]];
/** Changes after which disk use and the jobs' verdicts are read again. */
const EXTRAS_EVENTS = new Set(["queued", "ended", "files_deleted", "imported"]);

export class HistoryView {
  /** @param {{store: import("./runstore.js").RunStore, onCompare: (ids: string[], note?: string) => void, onOpen: (scan: object) => void}} opts */
  constructor({ store, onCompare, onOpen }) {
    this.store = store;
    this.onCompare = onCompare;
    this.onOpen = onOpen;
    this.view = document.getElementById("view-history");
    this.table = document.getElementById("history");
    this.body = this.table.querySelector("tbody");
    this.selected = new Set(); // run ids; a run deleted anywhere leaves it
    this.armed = null; // {id, action, timer}: the run whose action awaits its confirming click
    this.rows = new Map(); // key (run id, or group-<comparison id>) -> {tr, scan, look}
    this.verdicts = new Map();
    this.station = "";
    this.dirty = true; // the store changed while the view was hidden
    this.extras = null; // the storage / verdicts load in flight
    this.compareBtn = document.getElementById("compare-selected");
    this.compareBtn.addEventListener("click", () => this.onCompare(this.selection()));
    document.getElementById("history-refresh").addEventListener("click", () => this.reload());
    for (const [id] of FILTERS) {
      document.getElementById(id).addEventListener("change", () => this.render());
    }
    document.getElementById("retention-form").addEventListener("submit", (ev) => {
      ev.preventDefault();
      this._applyRetention();
    });
    document.getElementById("select-all").addEventListener("change", (ev) => {
      for (const s of this.scans) {
        if (ev.target.checked) this.selected.add(s.id);
        else this.selected.delete(s.id);
      }
      this.render();
    });
    this.body.addEventListener("click", (ev) => this._onClick(ev));
    this.body.addEventListener("change", (ev) => this._onChange(ev));
    store.subscribe((change) => this._onStore(change));
  }

  /** Offer the parts in the part filter. */
  setParts(parts) {
    const select = document.getElementById("filter-part");
    const chosen = select.value;
    select.replaceChildren(el("option", { value: "" }, "all"), ...parts.map((p) => el("option", { value: p.name }, p.name)));
    select.value = parts.some((p) => p.name === chosen) ? chosen : "";
  }

  /** The runs listed: the store's newest, through the filters. */
  get scans() {
    const want = FILTERS.map(([id, key]) => [key, document.getElementById(id).value]).filter(([, v]) => v);
    return this.store.list().filter((s) => want.every(([key, v]) => s[key] === v)).slice(0, PAGE);
  }

  /** The selected runs that still exist, in the order they were selected. */
  selection() {
    return [...this.selected].filter((id) => this.store.has(id));
  }

  /** Draw again from the store, with disk use and verdicts read again (the tab shown). */
  async refresh() {
    this.render();
    await this._loadExtras();
  }

  /** The Refresh button: the list itself read again (GET /api/scans), then drawn. */
  async reload() {
    try {
      await this.store.refresh();
    } catch (err) {
      showError("Loading the run history failed", err);
    }
    await this.refresh();
  }

  _onStore(change) {
    if (change.type === "deleted") this._forget(change.id);
    if (change.type === "reset") for (const id of this.selected) if (!this.store.has(id)) this._forget(id);
    if (change.type === "reset" || EXTRAS_EVENTS.has(change.event) || change.type === "deleted") this._extrasSoon();
    this._renderSoon();
  }

  /** A run that is gone leaves the selection and its armed action. */
  _forget(id) {
    this.selected.delete(id);
    if (this.armed?.id === id) {
      clearTimeout(this.armed.timer);
      this.armed = null;
    }
  }

  /** Redraw once after a burst of changes (only while the view is shown). */
  _renderSoon() {
    this.dirty = true;
    if (this.view.hidden || this._soon) return;
    this._soon = true;
    queueMicrotask(() => {
      this._soon = false;
      if (this.dirty && !this.view.hidden) this.render();
    });
  }

  _extrasSoon() {
    if (this.view.hidden) return;
    clearTimeout(this._extrasTimer);
    this._extrasTimer = setTimeout(() => this._loadExtras(), 300);
  }

  /** Disk use (GET /api/storage) and the verdicts of inspection jobs' runs. */
  async _loadExtras() {
    if (this.extras) return this.extras;
    this.extras = (async () => {
      const [storage, verdicts] = await Promise.all([
        api.get("/api/storage").catch(() => null),
        api.get("/api/jobs/verdicts").catch(() => null),
      ]);
      // Runs started for an inspection job (measure.js) show the job's OK/NG.
      this.verdicts = new Map((verdicts ? verdicts.data : []).map((v) => [v.run_id, v]));
      this._renderStorage(storage);
      this.render();
    })();
    try {
      await this.extras;
    } finally {
      this.extras = null;
    }
  }

  render() {
    this.dirty = false;
    const scans = this.scans;
    const filtered = FILTERS.some(([id]) => document.getElementById(id).value);
    const count = this.store.count;
    document.getElementById("history-count").textContent = filtered
      ? `${scans.length} run${scans.length === 1 ? "" : "s"} match`
      : count > scans.length ? `${scans.length} of ${count} runs` : `${count} run${count === 1 ? "" : "s"}`;
    this._sync(grouped(scans));
    document.getElementById("history-empty").hidden = scans.length > 0;
    const n = this.selection().length;
    this.compareBtn.disabled = n === 0;
    this.compareBtn.textContent = n ? `Compare selected (${n})` : "Compare selected";
    this.compareBtn.dataset.count = String(n);
    const all = document.getElementById("select-all");
    all.checked = scans.length > 0 && scans.every((s) => this.selected.has(s.id));
    all.indeterminate = !all.checked && scans.some((s) => this.selected.has(s.id));
  }

  _look(s) {
    return {
      selected: this.selected.has(s.id),
      armed: this.armed?.id === s.id ? this.armed.action : null,
      verdict: this.verdicts.get(s.id) ?? null,
      station: this.station,
    };
  }

  /** Make the table's rows those of `items` without redrawing what did not change: a
   * run's row is built again only when its run or its look changed, and then only the
   * cells whose markup differs are replaced. */
  _sync(items) {
    const keep = new Set(items.map((item) => item.key));
    for (const [key, kept] of this.rows) {
      if (!keep.has(key)) {
        kept.tr.remove();
        this.rows.delete(key);
      }
    }
    items.forEach((item, i) => {
      const kept = this.rows.get(item.key);
      const look = item.scan ? this._look(item.scan) : null;
      const same = kept && item.scan && kept.scan === item.scan && sameLook(kept.look, look);
      if (!same) {
        const fresh = item.scan ? runRow(item.scan, look) : groupRow(item);
        if (kept) patchRow(kept.tr, fresh);
        this.rows.set(item.key, { tr: kept ? kept.tr : fresh, scan: item.scan, look });
      }
      const { tr } = this.rows.get(item.key);
      if (this.body.children[i] !== tr) this.body.insertBefore(tr, this.body.children[i] ?? null);
    });
  }

  // ------------------------------------------------------------------ actions

  /** Every click on the table: the control's action on the run its row names, as the
   * store holds that run now. */
  _onClick(ev) {
    const control = ev.target.closest("[data-action]");
    if (!control || !this.body.contains(control)) return;
    const action = control.dataset.action;
    if (action === "open-comparison") {
      this._openComparison(control.closest("tr").dataset.comparisonId);
      return;
    }
    const id = control.closest("tr[data-scan-id]")?.dataset.scanId;
    const scan = id ? this.store.get(id) : null;
    if (!scan) return;
    if (action === "open") this.onOpen(scan);
    else if (action === "abort") this._abort(id);
    else if (action === "delete") this._armed(id, action, () => this._delete(id));
    else if (action === "delete-files") this._armed(id, action, () => this._deleteFiles(id));
  }

  _onChange(ev) {
    const control = ev.target.closest("[data-action]");
    const id = control?.closest("tr[data-scan-id]")?.dataset.scanId;
    if (!id) return;
    if (control.dataset.action === "select") {
      if (control.checked) this.selected.add(id);
      else this.selected.delete(id);
      this.render();
    } else if (control.dataset.action === "reprocess") {
      const [asw_method, centres] = control.value.split("/");
      control.value = "";
      if (asw_method) this._reprocess(id, asw_method, centres);
    }
  }

  /** A destructive action takes two clicks; the armed state (the first) is kept by run
   * id and action, so a redraw keeps it, and falls back after 4 s. */
  async _armed(id, action, run) {
    if (!(this.armed?.id === id && this.armed?.action === action)) {
      if (this.armed) clearTimeout(this.armed.timer);
      const timer = setTimeout(() => {
        this.armed = null;
        this.render();
      }, 4000);
      this.armed = { id, action, timer };
      this.render();
      return;
    }
    clearTimeout(this.armed.timer);
    this.armed = null;
    this.render();
    const button = () => this.body.querySelector(`tr[data-scan-id="${id}"] button[data-action="${action}"]`);
    if (button()) button().disabled = true;
    try {
      await run();
    } finally {
      if (button()) button().disabled = false;
    }
  }

  async _delete(id) {
    const name = runName(this.store.get(id));
    try {
      await api.del(`/api/scans/${encodeURIComponent(id)}`);
      this.store.remove(id);
      showMessage(`Deleted run ${name}`, "info");
    } catch (err) {
      showError(`Deleting run ${name} failed`, err);
    }
  }

  /** The space freed is the run's disk use now less what the answer says is left: the
   * run is read again first (its folder may have changed since the feed last said it,
   * and a row never keeps the run it was drawn from), then taken from the store. */
  async _deleteFiles(id) {
    const name = runName(this.store.get(id));
    try {
      this.store.put(await api.get(`/api/scans/${encodeURIComponent(id)}`), "put");
      const before = this.store.get(id)?.disk_bytes ?? 0;
      const after = await api.del(`/api/scans/${encodeURIComponent(id)}/files`);
      const freed = Math.max(before - (after?.disk_bytes ?? 0), 0);
      if (after) this.store.put(after, "files_deleted");
      showMessage(`Deleted the clouds, meshes and frames of ${name} (${fmtBytes(freed)} freed); its metrics are kept`, "info");
    } catch (err) {
      showError(`Deleting the files of ${name} failed`, err);
    }
  }

  // A run that kept its frames can be replayed with other settings: a new run in the list.
  async _reprocess(id, asw_method, centres) {
    const name = runName(this.store.get(id));
    try {
      const scan = await api.post(`/api/scans/${encodeURIComponent(id)}/reprocess`, { asw_method, centres });
      this.store.put(scan, scan.status === "queued" ? "queued" : "imported");
      showMessage(`Reprocessing run ${name} (${asw_method}, ${centres})`, "info");
    } catch (err) {
      showError(`Reprocessing run ${name} failed`, err);
    }
  }

  async _abort(id) {
    try {
      this.store.put(await api.post(`/api/scans/${encodeURIComponent(id)}/abort`), "state");
    } catch (err) {
      showError(`Aborting run ${runName(this.store.get(id))} failed`, err);
    }
  }

  // Every run of the comparison (also those a filter or the page left out), oldest first.
  async _openComparison(group) {
    try {
      const q = new URLSearchParams({ comparison_id: group, limit: "50" });
      const { data } = await api.get(`/api/scans?${q}`);
      const runs = data.slice().reverse();
      if (!runs.length) throw new Error("its runs were deleted");
      const parts = [...new Set(runs.map((r) => r.part))].join(", ");
      this.onCompare(runs.map((r) => r.id), `comparison ${group.slice(0, 8)} of ${parts}: ${runs.map((r) => r.label || r.mode).join(", ")}`);
    } catch (err) {
      showError("Opening the comparison failed", err);
    }
  }

  // ------------------------------------------------------------------ storage

  /** PUT /api/storage/retention from the form: empty fields are no limit; a decimal
   * comma is read as a point; a bad number is refused here with a message. */
  async _applyRetention() {
    const status = document.getElementById("retention-status");
    const read = (id, integer) => {
      const text = document.getElementById(id).value.trim().replace(",", ".");
      if (!text) return null;
      const v = Number(text);
      if (!Number.isFinite(v) || v <= 0 || (integer && !Number.isInteger(v))) {
        throw new Error(`${id === "keep-runs" ? "keep last" : "at most"}: "${text}" is not a ${integer ? "whole number" : "number"} above 0`);
      }
      return v;
    };
    let body;
    try {
      body = { keep_runs: read("keep-runs", true), keep_gb: read("keep-gb", false) };
    } catch (err) {
      status.textContent = err.message;
      return;
    }
    const apply = document.getElementById("retention-apply");
    status.textContent = "applying…";
    apply.disabled = true;  // one PUT at a time: the line then says what this one did
    try {
      const storage = await api.put("/api/storage/retention", body);
      const n = storage.deleted?.length ?? 0;
      for (const id of storage.deleted ?? []) this.store.remove(id);
      status.textContent = `applied: ${n} run${n === 1 ? "" : "s"} deleted`;
      this._renderStorage(storage);
    } catch (err) {
      status.textContent = "";
      showError("Setting the retention failed", err);
    } finally {
      apply.disabled = false;
    }
  }

  _renderStorage(storage) {
    const box = document.getElementById("history-storage");
    if (!box) return;
    if (!storage) {
      box.textContent = "";
      return;
    }
    const r = storage.retention ?? {};
    const keep = [r.keep_runs ? `last ${r.keep_runs} runs` : "", r.keep_gb ? `${r.keep_gb} GB` : ""].filter(Boolean);
    for (const [id, v] of [["keep-runs", r.keep_runs], ["keep-gb", r.keep_gb]]) {
      const input = document.getElementById(id);
      if (input && document.activeElement !== input && !input.dataset.touched) input.value = v ?? "";
    }
    box.textContent = `Disk: ${fmtBytes(storage.runs_bytes)} in ${storage.runs} run${storage.runs === 1 ? "" : "s"}`
      + ` · data ${fmtBytes(storage.data_bytes)} · ${fmtBytes(storage.free_bytes)} free`
      + ` · retention: ${keep.length ? `keep ${keep.join(", ")}` : "keep all"}`;
    box.title = `${storage.data_dir}: runs ${storage.runs_bytes} bytes, whole data directory `
      + `${storage.data_bytes} bytes (as du -s -B1 counts); set retention with PUT /api/storage/retention `
      + "or STRIPESCAN_KEEP_RUNS / STRIPESCAN_KEEP_GB";
  }
}

function sameLook(a, b) {
  return a && b && a.selected === b.selected && a.armed === b.armed
    && a.verdict === b.verdict && a.station === b.station;
}
