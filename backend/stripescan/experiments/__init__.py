"""Offline evaluation of exposure control: the baselines (best fixed exposure, HDR
profiles), comparisons of runs by label with their plots, studies over seeds on Dask,
their statistics and summaries. Dask and matplotlib are imported by the modules that
use them only (``study.py``, the plots), so the service can run comparisons without
them installed (the ``study`` and ``plots`` extras)."""
