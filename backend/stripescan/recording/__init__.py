"""The run-folder format: the run's records (``records.py``: its configuration, one
row of frames.csv per frame, the result), the files written as a run goes
(``outputs.py``: :class:`Recorder` and its writer thread, report.json), kept frames
and their replay (``replay.py``: ``FrameWriter``, ``ReplayRig``, report reading)."""
