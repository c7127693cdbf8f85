"""Recordings of other scanners brought into our run-folder format, one module per format.

Each format module reads its scanner's frames and configuration, checks all of it
before anything is written, and writes a recording: kept frames
(:class:`~stripescan.recording.replay.FrameWriter`), their stage positions (a
turntable's angles), calibration.json. Processing the recording is the scan layer's
(:mod:`stripescan.scan.turntable`). A second format (Horus, a folder of images with a
JSON of angles) is one more module here with the same two functions as
:mod:`.fabscan`: ``read_setup`` and ``write_recording``.
"""

from stripescan.recording.imports.common import ImportedRecording, ImportFormatError

FORMATS: tuple[str, ...] = ("fabscan",)
"""The formats ``stripescan import`` knows (a module of this package each)."""

__all__ = ["FORMATS", "ImportFormatError", "ImportedRecording"]
