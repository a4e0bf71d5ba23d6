"""The study: papermill runner, run folders, provenance, the HTML report, and the orchestration the
cross-scene (07) and real-data (08) notebooks call."""
from .rundir import RunDir, write_metrics

__all__ = ["RunDir", "write_metrics"]
