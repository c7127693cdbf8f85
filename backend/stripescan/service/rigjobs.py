"""Measurements on the workstation's rig between runs: Ta and Tb of a comparison (with
its best-fixed sweep) and a set point.

Each is a job of the :class:`~stripescan.service.queue.RunQueue` (``run_job``): it runs
on the scan worker, so the rig it opens through the factory is the only one open, and
closes it before the next run or job starts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from stripescan.devices import RigFactory
from stripescan.experiments.baselines import FixedSweep, find_best_fixed
from stripescan.experiments.compare import best_fixed_sweep_ms, check_labels, comparison_runs
from stripescan.parts import Part
from stripescan.scan import ScanConfig, find_ta_tb
from stripescan.scan.rotary import placed
from stripescan.scan.setpoint import SetPointStudy, measure_set_point
from stripescan.schemas.compare import CompareCreate
from stripescan.schemas.setpoint import SetPointCreate
from stripescan.service.errors import InvalidRequest
from stripescan.service.placement import check_placement
from stripescan.stripe import BpnnModel


@dataclass(frozen=True)
class Settled:
    """What a comparison measures before its runs are queued.

    Attributes:
        ta_ms, tb_ms: Ta and Tb, ms (:func:`stripescan.scan.find_ta_tb`).
        sweep: the best-fixed sweep, when the comparison has a ``best_fixed`` or a
            ``fixed_oracle`` run.
    """

    ta_ms: float
    tb_ms: float
    sweep: FixedSweep | None


def placed_compare(part: Part, body: CompareCreate, *, kind: str,
                   stage_kind: str = "linear") -> CompareCreate:
    """The comparison with its ``stage`` settled where its part sits (as a scan's:
    :func:`~stripescan.service.placement.check_placement`).

    Raises:
        InvalidRequest: a field that does not fit there.
    """
    probe = ScanConfig(part=body.part, step_mm=body.step_mm, start_mm=body.start_mm,
                       stop_mm=body.stop_mm, stage=body.stage, step_deg=body.step_deg)
    placed = check_placement(part, probe, kind=kind, stage_kind=stage_kind)
    return body.model_copy(update={"stage": placed.stage})


def settle(part: Part, body: CompareCreate, rigs: RigFactory,
           model: BpnnModel | None) -> Settled:
    """Ta and Tb of ``part``, then the best-fixed sweep if asked for (a rig each, one
    after the other, as before the queue ran them).

    Raises:
        RuntimeError: the band was reached on no profile.
        ValueError: a band or set point the models refuse.
    """
    part = placed(part, body.stage)
    ta, tb = find_ta_tb(part, controller=body.controller, seed=body.seed,
                        target_px=body.target_px, band_px=body.band_px, rig_factory=rigs,
                        model=model)
    sweep = None
    if body.runs is not None and {"best_fixed", "fixed_oracle"} & set(body.runs):
        sweep = find_best_fixed(part, seed=body.seed, exposures_ms=best_fixed_sweep_ms(ta, tb),
                                rig_factory=rigs, model=model)
    return Settled(ta, tb, sweep)


def comparison_configs(body: CompareCreate, settled: Settled,
                       calibration: str) -> list[tuple[str, ScanConfig]]:
    """The (label, config) pairs a comparison queues once Ta, Tb and the sweep are known.

    Raises:
        InvalidRequest: a run its settling cannot give (fixed_oracle without a truth).
    """
    base = ScanConfig(part=body.part, step_mm=body.step_mm, start_mm=body.start_mm,
                      stop_mm=body.stop_mm, stage=body.stage, step_deg=body.step_deg,
                      asw_method=body.asw_method, seed=body.seed,
                      band_px=(float(body.band_px[0]), float(body.band_px[1])),
                      target_px=body.target_px, calibration=calibration)
    sweep = settled.sweep
    try:
        return comparison_runs(base, settled.ta_ms, settled.tb_ms, (body.controller,),
                               labels=None if body.runs is None else check_labels(body.runs),
                               best_fixed_ms=None if sweep is None else sweep.best_points_ms,
                               oracle_ms=None if sweep is None else sweep.oracle_ms)
    except ValueError as exc:  # fixed_oracle of a part without a truth
        raise InvalidRequest("runs", str(exc)) from None


def set_point(part: Part, body: SetPointCreate, stages_mm: Sequence[float], rigs: RigFactory,
              model: BpnnModel | None) -> SetPointStudy:
    """The set point of ``part`` on ``stages_mm`` (:func:`measure_set_point`), on a rig
    opened for it and closed after.

    Raises:
        ValueError: what the method raises.
    """
    with rigs(part, body.seed, None) as rig:
        return measure_set_point(rig, stages_mm, method=body.method, frames=body.frames,
                                 model=model)
