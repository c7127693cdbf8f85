"""Calibration from target images: the camera, the laser plane and the scan direction.

The workflow around the maths of :mod:`stripescan.geometry` (chessboard,
planefit, sensorframe): a manifest of views (:mod:`.manifest`), their images, the
stripe centres on the board (:mod:`.stripes`) and the calibration.json file
(:mod:`.result`). :func:`run_calibration` writes nothing; :func:`write_calibration`
writes the result atomically.
"""

from stripescan.calibrate.manifest import (
    LASER_CHANNELS,
    CalibrationError,
    LaserChannel,
    Manifest,
    Pattern,
    ViewSpec,
    read_manifest,
)
from stripescan.calibrate.result import CalibrationResult, ViewReport, write_calibration
from stripescan.calibrate.stripes import BoardStripe, board_stripe
from stripescan.calibrate.workflow import CalibrationLimits, run_calibration

__all__ = [
    "LASER_CHANNELS",
    "BoardStripe",
    "CalibrationError",
    "CalibrationLimits",
    "CalibrationResult",
    "LaserChannel",
    "Manifest",
    "Pattern",
    "ViewReport",
    "ViewSpec",
    "board_stripe",
    "read_manifest",
    "run_calibration",
    "write_calibration",
]
