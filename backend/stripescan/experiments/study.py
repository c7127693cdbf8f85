"""A study: a grid of scans (part x run label x seed x sensor variant) on Dask distributed.

Each scan is one task; the runs of a label are those of
:func:`stripescan.experiments.compare.comparison_runs` (so a label added there is a label
here), and the exposures Ta and Tb they stand on are settled once per part, seed
and variant in a task of their own, which the scans of that group wait for. The
tasks are top-level functions of this module: a worker imports them, reads the
BPNN once per process (:func:`stripescan.stripe.default_model` is cached) and
loads each part once. Each task returns one row: the scan's identity and every
scalar metric of its run (wall-clock timings left out: they differ between two
runs of the same scan). The statistics over seeds are in
:mod:`stripescan.experiments.summary`.

By default the tasks run on a :class:`distributed.LocalCluster` of worker
processes on this machine; ``scheduler="tcp://host:port"`` sends them to a
running cluster (``dask scheduler`` and ``dask worker tcp://host:port``).
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import IO, Any

from stripescan.devices.factory import simulated_rig
from stripescan.devices.protocols import Faults, Rig
from stripescan.experiments.baselines import find_best_fixed
from stripescan.experiments.compare import RUN_LABELS, best_fixed_sweep_ms, comparison_runs
from stripescan.experiments.matched import MATCHED_KEY, match_rows, run_points
from stripescan.parts import Part, load_part
from stripescan.parts.material import physical_speckle_contrast
from stripescan.recording.records import ScanConfig
from stripescan.scan.engine import run_scan
from stripescan.scan.metrics import truth_normal_errors
from stripescan.scan.settle import find_ta_tb
from stripescan.stripe import BpnnModel, default_model

WALL_CLOCK_METRICS = frozenset({"loop_s", "loop_fps", "surface_s"})
"""Metrics that time the computer, not the scan: left out of a study's rows."""

IDENTITY = ("part", "variant", "label", "seed", "ta_ms", "tb_ms", "mode", "controller",
            "exposure_ms", "status", "error")
"""The first columns of a row: which scan it is and how it ran."""


class StudyError(Exception):
    """A study that cannot start: a bad grid, or no scheduler."""


class TaskError(StudyError):
    """A task of a running study failed (its scan named, with the error)."""


@dataclass(frozen=True)
class Variant:
    """A setting of the simulated sensor: overrides of its device models' fields.

    Attributes:
        name: the variant's name in the rows ("default": the shipped models).
        sensor: (field, value) overrides of the simulated sensor model (``SensorModel``).
        optics: the same for its optics (``Optics``).
        laser: the same for its laser (``LaserModel``).
        material: the same for the part's :class:`~stripescan.parts.Material`
            (applied after ``physical_speckle``).
        physical_speckle: scan every part with the speckle contrast estimated from
            its material (:func:`~stripescan.parts.material.physical_speckle_contrast`)
            instead of its preset's.
    """

    name: str = "default"
    sensor: tuple[tuple[str, Any], ...] = ()
    optics: tuple[tuple[str, Any], ...] = ()
    laser: tuple[tuple[str, Any], ...] = ()
    material: tuple[tuple[str, Any], ...] = ()
    physical_speckle: bool = False

    def part(self, part: Part) -> Part:
        """``part`` with this variant's material (itself when the variant changes none)."""
        if not (self.material or self.physical_speckle):
            return part
        m = part.material
        if self.physical_speckle:
            m = replace(m, speckle_contrast=physical_speckle_contrast(m))
        return replace(part, material=replace(m, **dict(self.material)))

    def rig(self, part: Part, seed: int = 0, faults: Faults | None = None) -> Rig:
        """The simulated rig with this variant's models (a ``RigFactory``); the part's
        geometry is untouched, so truth errors are still against ``part``.

        Raises:
            TypeError: an override names a field the model does not have.
        """
        return simulated_rig(self.part(part), seed, faults, sensor=dict(self.sensor),
                             optics=dict(self.optics), laser=dict(self.laser))


DEFAULT_VARIANT = Variant()


@dataclass(frozen=True)
class StudySpec:
    """The grid of a study.

    Attributes:
        parts: part names (or manifest paths).
        labels: run labels of :func:`comparison_runs` ("Ta", "adaptive", ...).
        seeds: noise seeds; every (part, label, variant) runs once per seed.
        variants: sensor settings; each runs the whole grid.
        base: the settings every run starts from (its ``part``, ``seed``, mode,
            exposure and controller are set per scan).
        runs_dir: where each scan's files go (``<variant>/<part>/<label>/seed<N>``
            under it, written by the worker); None: no files.
    """

    parts: tuple[str, ...]
    labels: tuple[str, ...]
    seeds: tuple[int, ...]
    variants: tuple[Variant, ...] = (DEFAULT_VARIANT,)
    base: ScanConfig = field(default_factory=lambda: ScanConfig(part=""))
    runs_dir: Path | None = None

    def to_dict(self) -> dict[str, Any]:
        """The spec as JSON-ready data (study.json's ``spec``)."""
        return {"parts": list(self.parts), "labels": list(self.labels),
                "seeds": list(self.seeds), "variants": [asdict(v) for v in self.variants],
                "base": asdict(self.base),
                "runs_dir": None if self.runs_dir is None else str(self.runs_dir)}


@dataclass(frozen=True)
class ScanTask:
    """One scan of a study (picklable: it travels to a worker)."""

    part: str
    label: str
    seed: int
    variant: Variant
    base: ScanConfig
    runs_dir: Path | None = None

    @property
    def name(self) -> str:
        return f"{self.part} {self.label} seed {self.seed} ({self.variant.name})"


def labelled_runs(base: ScanConfig, ta_ms: float, tb_ms: float,
                  best_fixed_ms: float | None = None,
                  oracle_ms: float | None = None) -> dict[str, ScanConfig]:
    """Every run :func:`comparison_runs` offers, by label (:data:`RUN_LABELS`; best_fixed
    and fixed_oracle only with their sweep's exposures)."""
    missing = {"best_fixed": best_fixed_ms, "fixed_oracle": oracle_ms}
    labels = [lab for lab in RUN_LABELS if lab not in missing or missing[lab] is not None]
    return dict(comparison_runs(base, ta_ms, tb_ms, labels=labels, best_fixed_ms=best_fixed_ms,
                                oracle_ms=oracle_ms))


def known_labels() -> tuple[str, ...]:
    """The run labels a study can name (those of :func:`labelled_runs`)."""
    return tuple(labelled_runs(ScanConfig(part=""), 1.0, 2.0, best_fixed_ms=1.5, oracle_ms=1.5))


def study_tasks(spec: StudySpec) -> list[ScanTask]:
    """The grid's scans, in the order of its rows (part, variant, label, seed).

    Raises:
        StudyError: an empty grid, or a label :func:`known_labels` does not have.
    """
    if not (spec.parts and spec.labels and spec.seeds and spec.variants):
        raise StudyError("a study needs at least one part, run label, seed and variant")
    known = known_labels()
    unknown = [lab for lab in spec.labels if lab not in known]
    if unknown:
        raise StudyError(f"unknown run label {', '.join(unknown)} (known: {', '.join(known)})")
    return [ScanTask(part=p, label=lab, seed=s, variant=v, base=spec.base, runs_dir=spec.runs_dir)
            for p in spec.parts for v in spec.variants for lab in spec.labels for s in spec.seeds]


@functools.lru_cache(maxsize=16)
def _part(name: str) -> Part:
    """A part, loaded once per worker process."""
    return load_part(name)


def _model() -> BpnnModel:
    """The BPNN, read once per worker process (``default_model`` is cached)."""
    return default_model()


def settle_task(part: str, seed: int, variant: Variant, target_px: float,
                band_px: tuple[float, float], best_fixed: bool = False,
                ) -> tuple[float, float, float | None, float | None]:
    """Ta and Tb of one part, seed and variant (:func:`find_ta_tb`), and the best fixed
    and oracle exposures (:func:`find_best_fixed`, when ``best_fixed``: a study with
    best_fixed or fixed_oracle), ms."""
    ta, tb = find_ta_tb(_part(part), seed=seed, target_px=target_px, band_px=band_px,
                        rig_factory=variant.rig, model=_model())
    if not best_fixed:
        return ta, tb, None, None
    sweep = find_best_fixed(_part(part), seed=seed, exposures_ms=best_fixed_sweep_ms(ta, tb),
                            rig_factory=variant.rig, model=_model())
    return ta, tb, sweep.best_points_ms, sweep.oracle_ms


def scan_task(task: ScanTask,
              settled: tuple[float, float, float | None, float | None]) -> dict[str, Any]:
    """Run one scan of the study; its row (:data:`IDENTITY`, then its metrics)."""
    ta, tb, best_fixed_ms, oracle_ms = settled
    base = replace(task.base, part=task.part, seed=task.seed)
    runs = labelled_runs(base, ta, tb, best_fixed_ms, oracle_ms)
    if task.label not in runs:
        raise StudyError(f"{task.name}: no {task.label} run (the part's sweep has no truth)")
    config = runs[task.label]
    out_dir = (None if task.runs_dir is None else
               task.runs_dir / task.variant.name / task.part / task.label / f"seed{task.seed}")
    result = run_scan(config, part=_part(task.part), rig_factory=task.variant.rig,
                      model=_model(), out_dir=out_dir)
    row: dict[str, Any] = {
        "part": task.part, "variant": task.variant.name, "label": task.label, "seed": task.seed,
        "ta_ms": ta, "tb_ms": tb, "mode": config.mode,
        "controller": config.controller if config.mode == "adaptive" else None,
        "exposure_ms": config.exposure_ms, "status": result.status, "error": result.error,
    }
    row.update(metric_row(result.metrics))
    # the run's points keyed by (profile, column), for the matched RMSE (match_rows)
    row[MATCHED_KEY] = run_points(result.records, result.point_props,
                                  truth_normal_errors(result.points, _part(task.part)))
    return row


def metric_row(metrics: dict[str, Any]) -> dict[str, Any]:
    """The scalar metrics of a run (numbers, flags, notes), wall-clock timings left out."""
    return {k: v for k, v in metrics.items()
            if k not in WALL_CLOCK_METRICS and (v is None or isinstance(v, int | float | str))}


@contextmanager
def study_client(*, workers: int = 2, scheduler: str | None = None,
                 timeout_s: float = 5.0) -> Iterator[Any]:
    """A Dask client: on a new LocalCluster of ``workers`` single-threaded processes,
    or connected to ``scheduler`` (``tcp://host:port``); closed on exit.

    Raises:
        StudyError: no scheduler answered at ``scheduler`` within ``timeout_s``.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout_s, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise StudyError(f"no Dask scheduler answered at {scheduler} within "
                             f"{timeout_s:g} s ({type(exc).__name__})") from None
        try:
            yield client
        finally:
            client.close()
        return
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster, set_as_default=False) as client:
        yield client


def run_study(spec: StudySpec, client: Any, *, progress: IO[str] | None = None,
              reference: str | None = None) -> list[dict[str, Any]]:
    """Run every scan of ``spec`` on ``client``; their rows in grid order.

    Args:
        spec: the grid.
        client: a ``distributed.Client`` (:func:`study_client`).
        progress: where a one-line progress report is rewritten as scans finish
            (None: silent).
        reference: the label each row's matched truth RMSE is taken against
            (:func:`stripescan.experiments.matched.match_rows`; None: none).

    Raises:
        StudyError: a bad grid.
        TaskError: a task failed (named, with its error).
    """
    from distributed import as_completed

    tasks = study_tasks(spec)
    base = spec.base
    settled: dict[tuple[str, int, Variant], Any] = {}
    for t in tasks:
        key = (t.part, t.seed, t.variant)
        if key not in settled:
            settled[key] = client.submit(settle_task, t.part, t.seed, t.variant, base.target_px,
                                         base.band_px,
                                         bool({"best_fixed", "fixed_oracle"} & set(spec.labels)),
                                         pure=False)
    futures = {client.submit(scan_task, t, settled[(t.part, t.seed, t.variant)], pure=False): i
               for i, t in enumerate(tasks)}
    rows: list[dict[str, Any] | None] = [None] * len(tasks)
    show = _progress_line(progress, len(tasks))
    for future in as_completed(futures, loop=client.loop):
        i = futures[future]
        try:
            rows[i] = future.result()
        except Exception as exc:  # a task's error, raised again here by dask
            for other in futures:
                other.cancel()
            raise TaskError(f"{tasks[i].name}: {type(exc).__name__}: {exc}") from exc
        show(tasks[i])
    return match_rows([r for r in rows if r is not None], reference=reference)


def _progress_line(stream: IO[str] | None, total: int) -> Callable[[ScanTask], None]:
    """A callback that rewrites one progress line on ``stream`` per finished scan."""
    t0 = time.monotonic()
    done = 0

    def show(task: ScanTask) -> None:
        nonlocal done
        done += 1
        if stream is None:
            return
        bar = "#" * (30 * done // total)
        stream.write(f"\rstudy [{bar:30s}] {done}/{total} scans, {time.monotonic() - t0:.0f} s"
                     f" (last: {task.name})")
        if done == total:
            stream.write("\n")
        stream.flush()
    return show
