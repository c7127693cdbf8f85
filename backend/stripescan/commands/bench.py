"""`stripescan bench`: rendering, stripe width, centres, per-frame processing and a
headless scan, timed on this machine. ``--out docs/benchmarks.md`` writes the table."""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from stripescan.commands import UsageError, emit


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frames", type=int, default=500, help="frames of the headless scan")
    p.add_argument("--repeats", type=int, default=200, help="repeats of the fast timings")
    p.add_argument("--out", type=Path, default=None, help="write a markdown table here")
    p.add_argument("--viewers", type=int, default=0,
                   help="instead: the frame rate of a served scan watched by this many "
                        "websocket viewers against none (docs/benchmarks.md, Load)")
    p.add_argument("--setpoint", action="store_true",
                   help="instead: POST /api/setpoint timed on four sample parts "
                        "(docs/benchmarks.md, The set point)")
    p.add_argument("--surface-only", action="store_true",
                   help="only the headless scan and its final surface (strips vs Delaunay)")


def _time(fn: Any, repeats: int) -> float:
    fn()
    best = []
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(repeats):
            fn()
        best.append((time.perf_counter() - t) / repeats)
    return min(best) * 1e3


def run_benchmarks(frames: int, repeats: int, *, surface_only: bool = False) -> dict[str, float]:
    """Every timing by name (ms unless the name says otherwise)."""
    out: dict[str, float] = {} if surface_only else _frame_benchmarks(repeats)
    out.update(_scan_benchmarks(frames, surface_only=surface_only))
    return out


def _frame_benchmarks(repeats: int) -> dict[str, float]:
    from stripescan.control import ControlConfig, make_controller
    from stripescan.devices import simulated_rig
    from stripescan.geometry import triangulate
    from stripescan.parts import load_part
    from stripescan.scan import measure_frame
    from stripescan.stripe import extract_centers
    from stripescan.stripe.benchmark import run_stripe_benchmarks

    out: dict[str, float] = {}
    for name in ("plate_matt_ceramic", "aluminum_stamped", "pink_concave", "mickey_mouse"):
        bench_part = load_part(name)
        rig = simulated_rig(bench_part)
        y = sum(bench_part.scan_range_mm) / 2
        out[f"render_ms[{name}]"] = _time(lambda r=rig, y=y: r.capture(3.0, y), max(repeats // 10, 10))
    out.update(run_stripe_benchmarks(repeats=repeats))
    rig = simulated_rig(load_part("plate_matt_ceramic"))
    frame = rig.capture(2.5, 30.0)
    ctrl = make_controller("linear", ControlConfig())
    state = ctrl.initial_state(2.5)

    def per_frame() -> None:
        ctrl.step(state, measure_frame(frame.image, frame.exposure_ms, config=ctrl.config,
                                       wide=ctrl.uses_wide_asw))
        c = extract_centers(frame.image)
        triangulate(c.columns, c.rows, rig.calibration, frame.stage_mm)

    out["per_frame_processing_ms"] = _time(per_frame, repeats)
    # A 10x over-exposed frame: the secant controller's extra wide-window GF.
    bright = rig.capture(25.0, 30.0)
    out["bright_frame_measurement_ms"] = _time(
        lambda: measure_frame(bright.image, bright.exposure_ms, config=ctrl.config, wide=True),
        max(repeats // 10, 10))
    out["kept_frame_png_ms"] = _kept_frame_ms(frame.image, max(repeats // 10, 10))
    return out


def _kept_frame_ms(image: Any, repeats: int) -> float:
    """Writing one kept frame (keep_frames) as its PNG, ms."""
    import tempfile

    import cv2

    from stripescan.recording.replay import PNG_PARAMS

    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "frame.png")
        return _time(lambda: cv2.imwrite(path, image, list(PNG_PARAMS)), repeats)


def _scan_benchmarks(frames: int, *, surface_only: bool) -> dict[str, float]:
    from stripescan.parts import load_part
    from stripescan.scan import ScanConfig, run_scan

    part = load_part("plate_matt_ceramic")
    lo = part.scan_range_mm[0]
    cfg = ScanConfig(part="plate_matt_ceramic", mode="adaptive", exposure_ms=2.5,
                     start_mm=lo, stop_mm=lo + 0.1 * (frames - 1), step_mm=0.1)
    t = time.perf_counter()
    result = run_scan(cfg)
    dt = time.perf_counter() - t
    out: dict[str, float] = {}
    out["scan_frames"] = float(len(result.records))
    out["scan_points"] = float(result.points.shape[0])
    # The scan's frame rate: capture (rendering) + ASW + control + centres +
    # triangulation + frames.csv, frame after frame.
    out["scan_fps"] = float(result.metrics["loop_fps"])
    # After the last frame: the final surface of all points, metrics, files.
    out["scan_surface_s"] = float(result.metrics["surface_s"])
    out["scan_total_s"] = dt
    out.update(_final_surface_benchmarks(result, part, step_mm=0.1))
    if not surface_only:
        out.update(_live_strip_benchmarks(result, part))
    return out


def _final_surface_benchmarks(result: Any, part: Any, *, step_mm: float) -> dict[str, float]:
    """The final surface of the scan's points by profiles and by one Delaunay of the
    whole cloud, on the same points: seconds and coverage (as the run's metrics)."""
    from stripescan.geometry import coverage, final_surface

    out: dict[str, float] = {}
    frame_of = result.point_props["frame"]
    x_range = (-part.size_mm[0] / 2, part.size_mm[0] / 2)
    stages = [r.stage_mm for r in result.records]
    y_range = (min(stages), max(stages))
    for method in ("strips", "delaunay"):
        t, cpu = time.perf_counter(), time.process_time()
        surface = final_surface(result.points, frame_of, step_y_mm=step_mm, method=method)
        out[f"final_surface_s[{method}]"] = time.perf_counter() - t
        # CPU time too: on a shared machine it varies less with the others' load.
        out[f"final_surface_cpu_s[{method}]"] = time.process_time() - cpu
        out[f"final_surface_faces[{method}]"] = float(surface.n_faces)
        out[f"final_surface_coverage_pct[{method}]"] = 100.0 * coverage(
            surface, x_range, y_range, 0.5)
    for kind in ("s", "cpu_s"):
        out[f"final_surface_speedup[{kind}]"] = (out[f"final_surface_{kind}[delaunay]"]
                                                 / out[f"final_surface_{kind}[strips]"])
    return out


def _live_strip_benchmarks(result: Any, part: Any) -> dict[str, float]:
    """The 3D view's growing surface: one strip, triangulated on the viewer's thread
    (27 profiles: a strip at the camera's 54 fps; 80: the most one strip takes)."""
    from stripescan.geometry import live_grid_mm, strip_surface

    out: dict[str, float] = {}
    frame_of = result.point_props["frame"]
    order = np.argsort(frame_of, kind="stable")
    cuts = np.flatnonzero(np.diff(frame_of[order])) + 1
    profiles = np.split(result.points[order], cuts)
    grid = live_grid_mm(part.size_mm)
    for n in (27, 80):
        if len(profiles) > n:
            out[f"live_strip_ms[{n} profiles]"] = _time(
                lambda n=n: strip_surface(profiles[:n + 1], grid), 5)
    return out


def run(args: argparse.Namespace) -> int:
    if args.frames < 10 or args.repeats < 1:
        raise UsageError("--frames must be at least 10 and --repeats at least 1")
    if args.viewers < 0 or args.viewers > 500:
        raise UsageError("--viewers must be between 0 and 500")
    if args.setpoint:
        from stripescan.commands.setpointbench import setpoint_benchmark

        timed = setpoint_benchmark()
        emit(args, timed, "\n".join(
            f"{name}: {t['median_s']:.2f} s median, {t['worst_s']:.2f} s worst, favourite "
            f"{t['favourite_px']} px ({t['exposures_swept']} exposures)"
            for name, t in timed.items()))
        return 0
    if args.viewers:
        from stripescan.commands.loadbench import side_by_side

        load = side_by_side(args.viewers)
        lines = [f"headless loop (run_scan, paced at the camera's rate): "
                 f"{load['headless_paced_fps_median']:.1f} fps; unpaced "
                 f"{load['headless_unpaced_fps_median']:.1f} fps"]
        for key in ("thread", "process"):
            r = load[key]
            lines.append(
                f"served, scan in {'its own process' if key == 'process' else 'the service'}:"
                f" {r['fps_alone_median']:.1f} fps alone ({100 * load[f'{key}_served_vs_headless']:.0f}"
                f" % of headless), {r['fps_watched_median']:.1f} fps with {args.viewers} viewers "
                f"({100 * r['kept']:.0f} % kept); service CPU per frame "
                f"{r['server_cpu_ms_per_frame_alone']} / {r['server_cpu_ms_per_frame_watched']} ms")
        emit(args, load, "\n".join(lines))
        return 0
    res = run_benchmarks(args.frames, args.repeats, surface_only=args.surface_only)
    lines = ["| benchmark | value |", "| --- | --- |"]
    lines += [f"| {k} | {v:.4g} |" for k, v in res.items()]
    head = (f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"numpy {np.__version__}, Python {platform.python_version()}.")
    text = head + "\n\n" + "\n".join(lines)
    if args.out is not None:
        args.out.write_text("# stripescan bench\n\nWritten by `stripescan bench --out "
                            f"{args.out}`.\n\n{text}\n")
    emit(args, res, text)
    return 0
