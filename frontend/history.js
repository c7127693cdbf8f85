// History: every run the workstation keeps (GET /api/scans), with its metrics, files,
// disk use, abort / delete / delete files, comparisons grouped, and a selection to compare.
// Rows are kept by run id across the periodic refreshes and only the cells that changed
// are replaced, so a click on a row (a download, a button) is never lost to a redraw.

import { ACTIVE, FILE_NAMES, api, el, fileUrl, fmt, fmtDuration, fmtInt, showError, showMessage } from "./api.js";
import { runColor, runName, stepName } from "./names.js";

const PAGE = 200;

/** The exports of a run: [file, the run file it is made from, link text, what it is]. */
const EXPORTS = [
  ["mesh.stl", "mesh.ply", "stl", "the surface as binary STL"],
  ["cloud.csv", "cloud.ply", "xyz", "the points as CSV"],
];

function exportUrl(scanId, name) {
  return `/api/scans/${encodeURIComponent(scanId)}/export/${encodeURIComponent(name)}`;
}

function when(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  const today = new Date();
  const time = d.toLocaleTimeString("en-GB", { hour: "2-digit", minute: "2-digit", second: "2-digit" });
  return d.toDateString() === today.toDateString() ? time : `${d.toLocaleDateString("en-CA")} ${time}`;
}

/** Bytes as "812 kB", "23.4 MB", "1.20 GB" (decimal units, as df -H). */
export function fmtBytes(n) {
  if (!Number.isFinite(n)) return "–";
  if (n >= 1e9) return `${(n / 1e9).toFixed(2)} GB`;
  if (n >= 1e6) return `${(n / 1e6).toFixed(1)} MB`;
  return `${Math.round(n / 1e3)} kB`;
}

/** How long a run took (or has taken so far), s; null before it started. */
function durationS(scan) {
  if (!scan.started_at) return null;
  const end = scan.ended_at ? new Date(scan.ended_at) : new Date();
  return (end - new Date(scan.started_at)) / 1000;
}

function bandText(scan) {
  const band = scan.config?.band_px;
  return Array.isArray(band) && band.length === 2 ? `${fmt(band[0], 1)}–${fmt(band[1], 1)} px` : "–";
}

/** The runs in display order: each comparison's runs together (in the order they were
 * queued), where its newest run falls; a header row of the group before them. */
function grouped(scans) {
  const groups = new Map();
  for (const s of scans) {
    if (!s.comparison_id) continue;
    if (!groups.has(s.comparison_id)) groups.set(s.comparison_id, []);
    groups.get(s.comparison_id).push(s);
  }
  const out = [];
  const done = new Set();
  for (const s of scans) {
    if (!s.comparison_id) {
      out.push({ key: s.id, scan: s });
      continue;
    }
    if (done.has(s.comparison_id)) continue;
    done.add(s.comparison_id);
    const members = groups.get(s.comparison_id).slice().reverse();
    out.push({ key: `group-${s.comparison_id}`, group: s.comparison_id, members });
    for (const m of members) out.push({ key: m.id, scan: m });
  }
  return out;
}

export class HistoryView {
  /** @param {{onCompare: (ids: string[], note?: string) => void, onOpen: (scan: object) => void}} opts */
  constructor({ onCompare, onOpen }) {
    this.onCompare = onCompare;
    this.onOpen = onOpen;
    this.table = document.getElementById("history");
    this.body = this.table.querySelector("tbody");
    this.selected = new Set();
    this.scans = [];
    this.loading = null; // the load in flight
    this.again = false; // a refresh was asked for during it
    this.armed = null; // {id, action, timer}: the run whose delete awaits its confirming click
    this.rows = new Map(); // key (run id, or group-<comparison id>) -> its <tr>, kept across refreshes
    this.compareBtn = document.getElementById("compare-selected");
    this.compareBtn.addEventListener("click", () => this.onCompare([...this.selected]));
    document.getElementById("history-refresh").addEventListener("click", () => this.refresh());
    for (const id of ["filter-part", "filter-status", "filter-mode"]) {
      document.getElementById(id).addEventListener("change", () => this.refresh());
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
      this._render();
    });
  }

  /** Offer the parts in the part filter. */
  setParts(parts) {
    const select = document.getElementById("filter-part");
    select.replaceChildren(el("option", { value: "" }, "all"), ...parts.map((p) => el("option", { value: p.name }, p.name)));
  }

  /** Whether any listed run is queued or running (then the view keeps refreshing). */
  get hasActive() {
    return this.scans.some((s) => ACTIVE.has(s.status));
  }

  /** Load the list again. A call while a load is in flight is not lost: that load
   * may have been answered before what the caller changed, so one more follows it. */
  async refresh() {
    if (this.loading) {
      this.again = true;
      return this.loading;
    }
    this.loading = this._load();
    try {
      await this.loading;
    } finally {
      this.loading = null;
    }
    if (this.again) {
      this.again = false;
      await this.refresh();
    }
  }

  async _load() {
    const q = new URLSearchParams({ limit: String(PAGE) });
    for (const [id, key] of [["filter-part", "part"], ["filter-status", "status"], ["filter-mode", "mode"]]) {
      const v = document.getElementById(id).value;
      if (v) q.set(key, v);
    }
    try {
      const [{ data, count }, storage, verdicts] = await Promise.all([
        api.get(`/api/scans?${q}`),
        api.get("/api/storage").catch(() => null),
        api.get("/api/jobs/verdicts").catch(() => null),
      ]);
      this.scans = data;
      // Runs started for an inspection job (measure.js) show the job's OK/NG.
      this.verdicts = new Map((verdicts ? verdicts.data : []).map((v) => [v.run_id, v]));
      this._renderStorage(storage);
      document.getElementById("history-count").textContent =
        count > data.length ? `${data.length} of ${count} runs` : `${count} run${count === 1 ? "" : "s"}`;
      this._render();
    } catch (err) {
      showError("Loading the run history failed", err);
    }
  }

  _render() {
    const ids = new Set(this.scans.map((s) => s.id));
    this._sync(grouped(this.scans).map((item) => [item.key, item.scan ? this._row(item.scan) : this._groupRow(item)]));
    document.getElementById("history-empty").hidden = this.scans.length > 0;
    const n = [...this.selected].length;
    this.compareBtn.disabled = n === 0;
    this.compareBtn.textContent = n ? `Compare selected (${n})` : "Compare selected";
    const all = document.getElementById("select-all");
    all.checked = this.scans.length > 0 && this.scans.every((s) => this.selected.has(s.id));
    all.indeterminate = !all.checked && this.scans.some((s) => this.selected.has(s.id));
    // Forget selections of runs that were deleted.
    for (const id of this.selected) {
      if (!ids.has(id) && !this._filtered()) this.selected.delete(id);
    }
  }

  /** Make the table's rows those given ([key, fresh row]) without redrawing what did not
   * change: a kept row's cells are replaced only where their content differs. */
  _sync(items) {
    const keep = new Set(items.map(([key]) => key));
    for (const [key, tr] of this.rows) {
      if (!keep.has(key)) {
        tr.remove();
        this.rows.delete(key);
      }
    }
    items.forEach(([key, fresh], i) => {
      let tr = this.rows.get(key);
      if (!tr) {
        tr = fresh;
        this.rows.set(key, tr);
      } else {
        patchRow(tr, fresh);
      }
      if (this.body.children[i] !== tr) this.body.insertBefore(tr, this.body.children[i] ?? null);
    });
  }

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
    try {
      const storage = await api.put("/api/storage/retention", body);
      const n = storage.deleted?.length ?? 0;
      status.textContent = `applied: ${n} run${n === 1 ? "" : "s"} deleted`;
      this._renderStorage(storage);
      this.refresh();
    } catch (err) {
      status.textContent = "";
      showError("Setting the retention failed", err);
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

  _groupRow({ group, members }) {
    const parts = [...new Set(members.map((m) => m.part))].join(", ");
    const labels = members.map((m) => m.label || m.mode).join(", ");
    const open = el("button", {
      type: "button",
      class: "btn small",
      dataset: { action: "open-comparison" },
      title: "open these runs in Compare",
      onclick: () => this._openComparison(group),
    }, "Open comparison");
    return el("tr", { class: "group-row", dataset: { comparisonId: group } },
      el("td", { class: "sel" }),
      el("td", { colspan: "15" },
        el("span", { class: "group-title" }, `Comparison · ${parts}`),
        ` · ${members.length} run${members.length === 1 ? "" : "s"} here (${labels}) · `,
        el("span", { class: "id" }, group.slice(0, 8)), " ", open));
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

  _filtered() {
    return ["filter-part", "filter-status", "filter-mode"].some((id) => document.getElementById(id).value);
  }

  _row(s) {
    const m = s.metrics ?? {};
    const active = ACTIVE.has(s.status);
    const selected = this.selected.has(s.id);
    const check = el("input", {
      type: "checkbox",
      "aria-label": `select run ${runName(s)}`,
      dataset: { testid: `select-${s.id}` },
      checked: selected,
      onchange: (ev) => {
        if (ev.target.checked) this.selected.add(s.id);
        else this.selected.delete(s.id);
        this._render();
      },
    });
    const files = s.files_deleted_at
      ? [el("span", { class: "muted small", title: `clouds, meshes and frames deleted ${when(s.files_deleted_at)}; metrics kept` }, "files deleted"), " "]
      : [];
    files.push(...FILE_NAMES.map((name) =>
      s.files?.includes(name)
        ? el("a", {
          href: fileUrl(s.id, name),
          download: `${s.id.slice(0, 8)}-${name}`,
          title: `download ${name}`,
          dataset: { file: name },
        }, { "cloud.ply": "cloud", "mesh.ply": "mesh", "report.json": "report", "frames.csv": "csv" }[name])
        : null,
    ));
    // The same cloud and mesh in other formats (GET /api/scans/{id}/export/{name}; units mm).
    files.push(...EXPORTS.map(([name, from, text, what]) =>
      s.files?.includes(from)
        ? el("a", {
          href: exportUrl(s.id, name),
          download: `${s.id.slice(0, 8)}-${name}`,
          title: `download ${what} (mm)`,
          dataset: { file: name },
        }, text)
        : null,
    ));
    const actions = el("td", { class: "actions-cell" });
    // Another station's run of a shared history (docs/deployment.md): listed, not acted on.
    const elsewhere = Boolean(this.station && s.station && s.station !== this.station);
    actions.append(
      el("button", { type: "button", class: "btn link", title: "show in the Scan view", onclick: () => this.onOpen(s) }, active ? "watch" : "view"),
    );
    if (elsewhere) {
      actions.append(el("span", { class: "muted small", dataset: { station: s.station },
        title: `made on station ${s.station}: its files are kept there, and only it changes or deletes the run` }, `on ${s.station}`));
    } else if (active) {
      actions.append(el("button", { type: "button", class: "btn small danger", dataset: { action: "abort" }, onclick: () => this._abort(s) }, "Abort"));
    } else {
      if (s.config?.keep_frames && !s.files_deleted_at) actions.append(this._reprocessSelect(s));
      if (!s.files_deleted_at && (s.files?.includes("cloud.ply") || s.files?.includes("mesh.ply"))) {
        actions.append(this._armedButton(s, {
          action: "delete-files", text: "Delete files", confirm: "Confirm: delete files",
          title: "delete this run's clouds, meshes and frames; keep its row and metrics",
          run: () => this._deleteFiles(s),
        }));
      }
      actions.append(this._armedButton(s, {
        action: "delete", text: "Delete", confirm: "Confirm delete",
        title: "delete this run and its files", run: () => this._delete(s),
      }));
    }
    const status = el("span", { class: "badge", dataset: { status: s.status } }, s.status);
    const statusCell = el("td", {}, status);
    if (s.status === "running") statusCell.append(` ${Math.round((s.progress ?? 0) * 100)} %`);
    if (s.error) statusCell.append(el("span", { class: "err", title: s.error }, s.error));
    const verdict = this.verdicts ? this.verdicts.get(s.id) : null;
    if (verdict && verdict.measured) {
      const word = verdict.ok === true ? "OK" : verdict.ok === false ? "NG" : "not measured";
      statusCell.append(" ", el("span", { class: `badge job-verdict ${verdict.ok ? "ok" : "ng"}`,
        title: `job ${verdict.job}`, dataset: { verdict: word } }, word));
    }
    return el(
      "tr",
      { dataset: { scanId: s.id, status: s.status }, class: selected ? "selected" : null },
      el("td", { class: "sel" }, check),
      el("td", { class: "run-cell", title: `${runName(s)}\nrun ${s.id}` },
        el("span", { class: "run-swatch", style: `background:${runColor(s)}` }),
        el("span", { class: "run-name" }, runName(s)), el("br"),
        el("span", { class: "id" }, s.id.slice(0, 8)),
        s.comparison_id ? el("span", { class: "id" }, ` · comparison ${s.comparison_id.slice(0, 8)}`) : null,
        s.config?.reprocess
          ? el("span", { class: "id", dataset: { source: s.config.reprocess.source_id } }, ` · reprocessed from ${s.config.reprocess.source_id.slice(0, 8)}`)
          : null),
      statusCell,
      el("td", {}, when(s.started_at ?? s.created_at)),
      el("td", { class: "num", dataset: { col: "duration" } }, s.ended_at || !s.started_at ? fmtDuration(durationS(s)) : "…"),
      el("td", { class: "num", dataset: { col: "exposure" }, title: s.mode === "fixed" ? "exposure" : "start exposure" }, `${fmt(s.exposure_ms, 2)} ms`),
      el("td", { class: "num", dataset: { col: "step" } }, stepName(s)),
      el("td", { class: "num", dataset: { col: "band" } }, bandText(s)),
      el("td", { class: "num" }, fmtInt(s.frames)),
      el("td", { class: "num" }, fmtInt(s.points)),
      el("td", { class: "num" }, fmt(m.R_eff, 3)),
      el("td", { class: "num" }, fmt(m.R_in, 3)),
      el("td", { class: "num" }, fmt(m.truth_rmse_mm, 3)),
      el("td", { class: "num", dataset: { col: "disk" }, title: `${s.disk_bytes ?? 0} bytes on disk` }, fmtBytes(s.disk_bytes ?? NaN)),
      el("td", { class: "files" }, files),
      actions,
    );
  }

  // A destructive action takes two clicks. The armed state (the first click) survives a
  // refresh: it is kept by run id and action here, not in the button.
  _armedButton(s, { action, text, confirm, title, run }) {
    const armed = () => this.armed?.id === s.id && this.armed?.action === action;
    const button = el("button", {
      type: "button",
      class: armed() ? "btn small confirm" : "btn small",
      dataset: { action },
      title,
      onclick: async () => {
        const now = () => this.body.querySelector(`tr[data-scan-id="${s.id}"] button[data-action="${action}"]`) ?? button;
        if (!armed()) {
          if (this.armed) clearTimeout(this.armed.timer);
          const b = now();
          b.textContent = confirm;
          b.classList.add("confirm");
          const timer = setTimeout(() => {
            this.armed = null;
            const shown = now();
            shown.textContent = text;
            shown.classList.remove("confirm");
          }, 4000);
          this.armed = { id: s.id, action, timer };
          return;
        }
        clearTimeout(this.armed.timer);
        this.armed = null;
        const b = now();
        b.disabled = true;
        try {
          await run();
        } finally {
          b.disabled = false;
        }
        await this.refresh();
      },
    }, armed() ? confirm : text);
    return button;
  }

  async _delete(s) {
    try {
      await api.del(`/api/scans/${encodeURIComponent(s.id)}`);
      this.selected.delete(s.id);
      showMessage(`Deleted run ${runName(s)}`, "info");
    } catch (err) {
      showError(`Deleting run ${runName(s)} failed`, err);
    }
  }

  async _deleteFiles(s) {
    try {
      const after = await api.del(`/api/scans/${encodeURIComponent(s.id)}/files`);
      const before = s.disk_bytes ?? 0;
      const freed = Math.max(before - (after?.disk_bytes ?? 0), 0);
      showMessage(`Deleted the clouds, meshes and frames of ${runName(s)} (${fmtBytes(freed)} freed); its metrics are kept`, "info");
    } catch (err) {
      showError(`Deleting the files of ${runName(s)} failed`, err);
    }
  }

  // A run that kept its frames can be replayed with other settings: a new run in the list.
  _reprocessSelect(s) {
    const choices = [
      ["", "Reprocess…"],
      ["gf/gravity", "GF widths"],
      ["bpnn/steger", "Steger centres"],
      ["gf/steger", "GF + Steger"],
      ["bpnn/gravity", "BPNN + gravity"],
    ];
    return el("select", {
      class: "btn small",
      "aria-label": `reprocess run ${runName(s)}`,
      title: "replay this run's kept frames with other processing settings (a new run)",
      dataset: { action: "reprocess" },
      onchange: async (ev) => {
        const [asw_method, centres] = ev.target.value.split("/");
        ev.target.value = "";
        if (!asw_method) return;
        try {
          await api.post(`/api/scans/${encodeURIComponent(s.id)}/reprocess`, { asw_method, centres });
          showMessage(`Reprocessing run ${runName(s)} (${asw_method}, ${centres})`, "info");
          await this.refresh();
        } catch (err) {
          showError(`Reprocessing run ${runName(s)} failed`, err);
        }
      },
    }, ...choices.map(([value, text]) => el("option", { value }, text)));
  }

  async _abort(s) {
    try {
      await api.post(`/api/scans/${encodeURIComponent(s.id)}/abort`);
      await this.refresh();
    } catch (err) {
      showError(`Aborting run ${runName(s)} failed`, err);
    }
  }
}

/** Make a kept row like a freshly built one: its attributes, and each cell whose content
 * differs (cells that did not change stay the same elements, so a click on them lands). */
function patchRow(tr, fresh) {
  for (const { name } of [...tr.attributes]) if (!fresh.hasAttribute(name)) tr.removeAttribute(name);
  for (const { name, value } of [...fresh.attributes]) if (tr.getAttribute(name) !== value) tr.setAttribute(name, value);
  const cells = [...fresh.children];
  cells.forEach((cell, i) => {
    const old = tr.children[i];
    if (!old) tr.append(cell);
    else if (old.outerHTML !== cell.outerHTML) old.replaceWith(cell);
  });
  while (tr.children.length > cells.length) tr.lastElementChild.remove();
}
