"""`stripescan study`: a grid of scans (parts x run labels x seeds) on Dask distributed,
gathered into study.csv, summary.md (means, 95 % intervals, paired verdicts) and
study.json (what was run)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from stripescan.commands import UsageError, emit, require_extra
from stripescan.commands.measure import measure_runs, read_jobs
from stripescan.experiments.study import (
    StudyError,
    StudySpec,
    TaskError,
    known_labels,
    run_study,
    study_client,
    study_tasks,
)
from stripescan.experiments.summary import summarize, summary_markdown, write_csv
from stripescan.parts import PartError, load_part
from stripescan.scan import ScanConfig, write_json_atomic


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--parts", required=True, help="part names, comma separated")
    p.add_argument("--runs", required=True,
                   help=f"run labels, comma separated (known: {', '.join(known_labels())})")
    p.add_argument("--seeds", type=int, required=True,
                   help="seeds per run: 0 .. N-1 (at least 2 for intervals, 5 for the docs)")
    p.add_argument("--out", type=Path, required=True,
                   help="where study.csv, summary.md and study.json go")
    p.add_argument("--reference", default=None,
                   help="the label the others are compared with (default: the first of --runs)")
    p.add_argument("--workers", type=int, default=2,
                   help="worker processes of the local cluster (ignored with --scheduler)")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786, instead of a "
                        "local cluster")
    p.add_argument("--connect-timeout-s", type=float, default=5.0,
                   help="how long to wait for --scheduler to answer, s")
    p.add_argument("--step-mm", type=float, default=None,
                   help="profile spacing of every scan, mm (default: each part's)")
    p.add_argument("--start-mm", type=float, default=None,
                   help="scan range start of every part, mm (default: each part's)")
    p.add_argument("--stop-mm", type=float, default=None,
                   help="scan range end of every part, mm (default: each part's)")
    p.add_argument("--job", type=Path, default=None, metavar="JOB",
                   help="measure this job (docs/measure.md), or each job of this folder, "
                        "on every scan of its part: repeatability.csv and repeatability.md "
                        "(keeps the runs; a local cluster or a shared disk)")
    p.add_argument("--history", action="store_true",
                   help="record every scan as a run of the history: STRIPESCAN_DATABASE_URL "
                        "(a lab's shared PostgreSQL, docs/deployment.md), else the data "
                        "folder's stripescan.db; station STRIPESCAN_STATION")
    p.add_argument("--keep-runs", action="store_true",
                   help="write each scan's files under OUT/runs/<variant>/<part>/<label>/seed<N> "
                        "(on the workers' disks)")


def _names(text: str, option: str) -> tuple[str, ...]:
    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    if not names:
        raise UsageError(f"{option}: no name given")
    return names


def _check_part(name: str, start_mm: float | None, stop_mm: float | None) -> None:
    """The part exists and the scan range, where given, lies on it (UsageError if not)."""
    try:
        part = load_part(name)
    except PartError as exc:
        raise UsageError(f"--parts: {exc}") from exc
    start = part.scan_range_mm[0] if start_mm is None else start_mm
    stop = part.scan_range_mm[1] if stop_mm is None else stop_mm
    if not (math.isfinite(start) and math.isfinite(stop) and 0 <= start < stop <= part.size_mm[1]):
        raise UsageError(f"scan range [{start}, {stop}] mm must lie within {part.name}'s "
                         f"0..{part.size_mm[1]:g} mm and start before it stops")


def spec_of(args: argparse.Namespace) -> tuple[StudySpec, str]:
    """The study's grid and reference label from the command line (UsageError on bad input)."""
    parts = _names(args.parts, "--parts")
    for name in parts:
        _check_part(name, args.start_mm, args.stop_mm)
    labels = _names(args.runs, "--runs")
    if args.seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {args.seeds}")
    if not 1 <= args.workers <= 64:
        raise UsageError(f"--workers must be within [1, 64], got {args.workers}")
    if args.step_mm is not None and not (math.isfinite(args.step_mm)
                                         and 0.005 <= args.step_mm <= 10):
        raise UsageError(f"--step-mm must be within [0.005, 10] mm, got {args.step_mm}")
    if not (math.isfinite(args.connect_timeout_s) and 0 < args.connect_timeout_s <= 120):
        raise UsageError(f"--connect-timeout-s must be within (0, 120] s, "
                         f"got {args.connect_timeout_s}")
    reference = args.reference or labels[0]
    if reference not in labels:
        raise UsageError(f"--reference {reference} is not one of --runs ({', '.join(labels)})")
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    spec = StudySpec(parts=parts, labels=labels, seeds=tuple(range(args.seeds)),
                     base=ScanConfig(part="", step_mm=args.step_mm, start_mm=args.start_mm,
                                     stop_mm=args.stop_mm),
                     runs_dir=((args.out / "runs").resolve()
                               if args.keep_runs or args.job is not None else None))
    try:
        study_tasks(spec)
    except StudyError as exc:
        raise UsageError(f"--runs: {exc}") from exc
    return spec, reference


def _record(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Record the study's scans in the history (UsageError naming why it cannot)."""
    from stripescan.settings import Settings
    from stripescan.store import (
        DB_ERRORS,
        BadDatabaseURL,
        db_message,
        new_run_id,
        shown_url,
        utc_now,
    )
    from stripescan.store.engine import open_engine, sqlite_url
    from stripescan.store.studies import record_study

    settings = Settings()
    url = settings.database_url or sqlite_url(settings.data_dir)
    study_id = new_run_id()
    try:
        engine = open_engine(url)
        try:
            ids = record_study(engine, rows, study_id=study_id, station=settings.station,
                               when=utc_now())
        finally:
            engine.dispose()
    except BadDatabaseURL as exc:
        raise UsageError(f"--history: {exc}") from None
    except DB_ERRORS as exc:
        raise UsageError(f"--history: {shown_url(url)}: {db_message(exc)} (study.csv and "
                         "summary.md are written)") from None
    return {"url": shown_url(url), "study_id": study_id, "runs": ids,
            "station": settings.station}


def run(args: argparse.Namespace) -> int:
    require_extra("distributed", "study", what="a study")
    spec, reference = spec_of(args)
    jobs = [] if args.job is None else read_jobs(args.job)
    for job in jobs:
        if job.part not in spec.parts:
            raise UsageError(f"--job {args.job}: the part {job.part} of job {job.name} is "
                             f"not one of --parts")
    try:
        with study_client(workers=args.workers, scheduler=args.scheduler,
                          timeout_s=args.connect_timeout_s) as client:
            rows = run_study(spec, client, progress=sys.stderr, reference=reference)
    except TaskError as exc:  # the input was fine, a scan failed
        print(f"stripescan study: failed: {exc}", file=sys.stderr)
        return 1
    except StudyError as exc:
        raise UsageError(str(exc)) from exc
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, args.out / "study.csv")
    summary = summarize(rows, reference=reference)
    (args.out / "summary.md").write_text(summary_markdown(summary, reference=reference,
                                                         seeds=len(spec.seeds)))
    payload = {"spec": spec.to_dict(), "reference": reference, "scans": len(rows),
               "scheduler": args.scheduler, "workers": None if args.scheduler else args.workers,
               "files": ["study.csv", "summary.md"]}
    if jobs:
        payload["files"] += measure_runs(jobs, spec, args.out)
    if args.history:
        payload["history"] = _record(rows)
    write_json_atomic(args.out / "study.json", payload)
    emit(args, payload, f"{args.out}: {len(rows)} scans -> study.csv, summary.md, study.json")
    return 0
