"""`stripescan measure RUN_DIR --job job.json`: a job's tools on a run's cloud, with each
tool's values and OK/NG (docs/measure.md). Exit 0 whatever the verdict; 2 when the run
or the job cannot be read."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

from stripescan.commands import UsageError, emit
from stripescan.experiments.study import StudySpec
from stripescan.measure import Job, JobError, parse_job, read_cloud, run_job
from stripescan.measure.repeat import markdown, measured_values, spreads


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                   help="a run folder (its cloud.ply, or cloud.csv) or a cloud file")
    p.add_argument("--job", type=Path, required=True, metavar="JOB",
                   help="the job file (JSON: name, part, scan, tools)")


def read_job_file(path: Path) -> Any:
    """The job of a JSON file; UsageError when it cannot be read."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise UsageError(f"--job {path}: cannot read ({exc.strerror})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"--job {path}: not valid JSON ({exc})") from None
    try:
        return parse_job(data)
    except JobError as exc:
        raise UsageError(f"--job {path}: {exc}") from None


def read_jobs(path: Path) -> list[Job]:
    """The job of a file, or every ``*.json`` job of a folder (by name); UsageError when
    one cannot be read, the folder holds none, or two jobs inspect one part."""
    if not path.is_dir():
        return [read_job_file(path)]
    jobs = [read_job_file(f) for f in sorted(path.glob("*.json"))]
    if not jobs:
        raise UsageError(f"--job {path}: the folder holds no *.json job")
    parts = [j.part for j in jobs]
    twice = sorted({p for p in parts if parts.count(p) > 1})
    if twice:
        raise UsageError(f"--job {path}: more than one job inspects {', '.join(twice)}")
    return jobs


def _text(out: dict[str, Any]) -> str:
    lines = [f"job {out['job']}: {'OK' if out['ok'] else 'NG'}"]
    for t in out["tools"]:
        if t["error"]:
            lines.append(f"  {t['name']} ({t['type']}): error: {t['error']}")
            continue
        verdict = {True: "OK", False: "NG", None: "-"}[t["ok"]]
        vals = ", ".join(f"{k} {v:.4f} {t['units'][k]}" for k, v in t["values"].items())
        lines.append(f"  {t['name']} ({t['type']}): {verdict}  {vals}  ({t['points']} points)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    job = read_job_file(args.job)
    if not args.run_dir.exists():
        raise UsageError(f"{args.run_dir}: no such run folder")
    try:
        cloud = read_cloud(args.run_dir)
    except (OSError, ValueError) as exc:
        raise UsageError(f"{args.run_dir}: {exc}") from None
    out = run_job(job, cloud)
    emit(args, out, _text(out))
    return 0


# -- stripescan study --job: the job on every kept scan -----------------------------


def _measured_row(job: Job, folder: Path, **identity: Any) -> dict[str, Any]:
    """One scan's row: its identity, the job's values, OK/NG and the tools' errors."""
    row: dict[str, Any] = {**identity, "values": {}, "error": None}
    try:
        result = run_job(job, read_cloud(folder))
    except (OSError, ValueError) as exc:
        row["error"] = str(exc)
        return row
    row["values"] = measured_values(result)
    row["ok"] = result["ok"]
    errors = [f"{t['name']}: {t['error']}" for t in result["tools"] if t["error"]]
    row["error"] = "; ".join(errors) or None
    return row


def measure_runs(jobs: list[Job], spec: StudySpec, out: Path) -> list[str]:
    """Measure each job on every kept run of its part under ``out/runs``; write
    repeatability.csv (a row a scan, a column a value) and repeatability.md; their names."""
    rows: list[dict[str, Any]] = []
    assert spec.runs_dir is not None
    variants = sorted(p.name for p in spec.runs_dir.iterdir() if p.is_dir())
    for job in jobs:
        for variant in variants:
            for label in spec.labels:
                for seed in spec.seeds:
                    folder = spec.runs_dir / variant / job.part / label / f"seed{seed}"
                    rows.append(_measured_row(job, folder, variant=variant, part=job.part,
                                              label=label, seed=seed))
    columns = list(dict.fromkeys(k for r in rows for k in r["values"]))
    with (out / "repeatability.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["variant", "part", "label", "seed", "ok", "error", *columns])
        for r in rows:
            writer.writerow([r["variant"], r["part"], r["label"], r["seed"], r.get("ok", ""),
                             r["error"] or "", *(r["values"].get(c, "") for c in columns)])
    (out / "repeatability.md").write_text(markdown(spreads(rows), seeds=len(spec.seeds)))
    return ["repeatability.csv", "repeatability.md"]
