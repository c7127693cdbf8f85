"""The workstation's use-cases, without FastAPI: the run queue (one rig, FIFO), the run
publisher and its event bus, the scan manager over them, calibrations, own parts, the
part catalog, storage, analysis and profiling. The web adapter (``stripescan.api``)
maps their errors (``errors.py``) to HTTP."""
