// History: every run the workstation keeps (GET /api/scans), with its metrics, files,
// abort / delete, and a selection to compare.

import { ACTIVE, FILE_NAMES, api, el, fileUrl, fmt, fmtInt, showError, showMessage } from "./api.js";
import { runName } from "./live.js";

const PAGE = 200;

function when(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  const today = new Date();
  const time = d.toLocaleTimeString("en-GB", { hour: "2-digit", minute: "2-digit", second: "2-digit" });
  return d.toDateString() === today.toDateString() ? time : `${d.toLocaleDateString("en-CA")} ${time}`;
}

function modeText(scan) {
  return scan.mode === "fixed"
    ? `fixed ${fmt(scan.exposure_ms, 2)} ms`
    : `adaptive · ${scan.controller}`;
}

export class HistoryView {
  /** @param {{onCompare: (ids: string[]) => void, onOpen: (scan: object) => void}} opts */
  constructor({ onCompare, onOpen }) {
    this.onCompare = onCompare;
    this.onOpen = onOpen;
    this.table = document.getElementById("history");
    this.body = this.table.querySelector("tbody");
    this.selected = new Set();
    this.scans = [];
    this.loading = null; // the load in flight
    this.again = false; // a refresh was asked for during it
    this.armed = null; // {id, timer}: the run whose delete awaits its confirming click
    this.compareBtn = document.getElementById("compare-selected");
    this.compareBtn.addEventListener("click", () => this.onCompare([...this.selected]));
    document.getElementById("history-refresh").addEventListener("click", () => this.refresh());
    for (const id of ["filter-part", "filter-status", "filter-mode"]) {
      document.getElementById(id).addEventListener("change", () => this.refresh());
    }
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
      const { data, count } = await api.get(`/api/scans?${q}`);
      this.scans = data;
      document.getElementById("history-count").textContent =
        count > data.length ? `${data.length} of ${count} runs` : `${count} run${count === 1 ? "" : "s"}`;
      this._render();
    } catch (err) {
      showError("Loading the run history failed", err);
    }
  }

  _render() {
    const ids = new Set(this.scans.map((s) => s.id));
    this.body.replaceChildren(...this.scans.map((s) => this._row(s)));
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
    const files = FILE_NAMES.map((name) =>
      s.files?.includes(name)
        ? el("a", {
          href: fileUrl(s.id, name),
          download: `${s.id.slice(0, 8)}-${name}`,
          title: `download ${name}`,
          dataset: { file: name },
        }, { "cloud.ply": "cloud", "mesh.ply": "mesh", "report.json": "report", "frames.csv": "csv" }[name])
        : null,
    );
    const actions = el("td", { class: "actions-cell" });
    actions.append(
      el("button", { type: "button", class: "btn link", title: "show in the Scan view", onclick: () => this.onOpen(s) }, active ? "watch" : "view"),
    );
    if (active) {
      actions.append(el("button", { type: "button", class: "btn small danger", dataset: { action: "abort" }, onclick: () => this._abort(s) }, "Abort"));
    } else {
      if (s.config?.keep_frames) actions.append(this._reprocessSelect(s));
      actions.append(this._deleteButton(s));
    }
    const status = el("span", { class: "badge", dataset: { status: s.status } }, s.status);
    const statusCell = el("td", {}, status);
    if (s.status === "running") statusCell.append(` ${Math.round((s.progress ?? 0) * 100)} %`);
    if (s.error) statusCell.append(el("span", { class: "err", title: s.error }, s.error));
    return el(
      "tr",
      { dataset: { scanId: s.id, status: s.status }, class: selected ? "selected" : null },
      el("td", { class: "sel" }, check),
      el("td", { class: "run-cell", title: `run ${s.id}` }, runName(s), el("br"),
        el("span", { class: "id" }, s.label ? `${s.id.slice(0, 8)} · ${s.part} · ${modeText(s)}` : s.id.slice(0, 8)),
        s.config?.reprocess
          ? el("span", { class: "id", dataset: { source: s.config.reprocess.source_id } }, ` · reprocessed from ${s.config.reprocess.source_id.slice(0, 8)}`)
          : null),
      statusCell,
      el("td", {}, when(s.started_at ?? s.created_at)),
      el("td", { class: "num" }, fmtInt(s.frames)),
      el("td", { class: "num" }, fmtInt(s.points)),
      el("td", { class: "num" }, fmt(m.R_eff, 3)),
      el("td", { class: "num" }, fmt(m.R_in, 3)),
      el("td", { class: "num" }, fmt(m.truth_rmse_mm, 3)),
      el("td", { class: "files" }, files),
      actions,
    );
  }

  // The armed delete (the first click) survives a refresh that redraws the rows: it is
  // kept by run id here, not in the button the refresh replaces.
  _deleteButton(s) {
    const armed = () => this.armed?.id === s.id;
    const button = el("button", {
      type: "button",
      class: armed() ? "btn small confirm" : "btn small",
      dataset: { action: "delete" },
      title: "delete this run and its files",
      onclick: async () => {
        if (!armed()) {
          if (this.armed) clearTimeout(this.armed.timer);
          button.textContent = "Confirm delete";
          button.classList.add("confirm");
          const timer = setTimeout(() => {
            this.armed = null;
            const now = this.body.querySelector(`tr[data-scan-id="${s.id}"] button[data-action="delete"]`);
            if (now) {
              now.textContent = "Delete";
              now.classList.remove("confirm");
            }
          }, 4000);
          this.armed = { id: s.id, timer };
          return;
        }
        clearTimeout(this.armed.timer);
        this.armed = null;
        button.disabled = true;
        try {
          await api.del(`/api/scans/${encodeURIComponent(s.id)}`);
          this.selected.delete(s.id);
          showMessage(`Deleted run ${runName(s)}`, "info");
          await this.refresh();
        } catch (err) {
          button.disabled = false;
          showError(`Deleting run ${runName(s)} failed`, err);
        }
      },
    }, armed() ? "Confirm delete" : "Delete");
    return button;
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
