"""Analysis: step metrics, parallel sweeps, and the studies of the toolbox."""
from toolbox.analysis.metrics import integral_errors, step_metrics
from toolbox.analysis.sweep import run_parallel

__all__ = ["step_metrics", "integral_errors", "run_parallel"]
