"""Scripted step-response tests: what a design must meet, checked.

Two ways in:

- from pytest: :func:`step_response` runs one step (the quad-rotor loop with
  any controller and plant, or a plain FMU) and returns a
  :class:`StepResponse` with its metrics; :func:`assert_step` raises an
  ``AssertionError`` naming every violated requirement with its measured
  value;
- from a requirement file: ``toolbox test FILE.toml`` (:func:`load_spec`,
  :func:`run_spec`) runs every ``[[test]]`` in parallel, prints a table,
  writes JUnit XML for CI and, with ``--out``, the responses, plots and a
  ``summary.json``.

Requirements (all optional; a test passes when every one given holds)
----------------------------------------------------------------------
``overshoot_max_pct``
    Overshoot over the target, % of the step (python-control ``step_info``).
``rise_max_s``, ``settling_max_s``
    10-90 % rise time and 2 % settling time, s.
``steady_state_error_max``
    ``|target - final value|``, in the output's unit.
``iae_max``
    Integral of the absolute error ``|target - y|`` dt, unit times s.
``final_value_min``, ``final_value_max``
    The final value, in the output's unit (single-axis steps and FMUs).
``peak_tilt_max_rad``, ``saturation_max_s``
    Quad-rotor loops: the largest roll or pitch, rad; the time any rotor
    spends at its thrust limit, s.
``settling_spread_max_pct``
    ``xyz`` steps: (slowest - fastest) / fastest settling time of the
    three axes, % (the dissertation's axes arriving together).
``period_min_s``, ``period_max_s``
    Plain FMUs: the mean period of an oscillation over the second half of
    the run (:func:`oscillation_period`), s.

A plain-FMU test may also have a stimulus other than a step at t = 0
(``stimulus``, ``settle``, ``step_time``, no ``input`` for a free
response), array elements by FMI name, and a baseline: ``[test.baseline]``
with a recorded ``file`` (``toolbox test --accept`` writes it) or
``compare_to`` another model, within ``abs_tol``, ``rel_tol`` and
``time_tol`` (:func:`compare_traces`). :mod:`toolbox.pytest_plugin` lets
pytest collect the files.

On an ``xyz`` step the per-axis requirements hold for every axis; the
measured value reported is the worst axis's. The metrics are those of the
comparison studies (:func:`toolbox.analysis.metrics.step_metrics`).

The package's modules, one job each: :mod:`~toolbox.testing.verdicts`
(requirements and verdicts), :mod:`~toolbox.testing.runs` (the step runs),
:mod:`~toolbox.testing.baselines` (recorded and compared traces),
:mod:`~toolbox.testing.specs` (requirement files) and
:mod:`~toolbox.testing.reports` (tables, JUnit, figures).
"""
from toolbox.testing.baselines import (
                                       assert_matches,
                                       check_baseline,
                                       compare_traces,
                                       read_trace,
                                       trace_text,
                                       write_trace,
)
from toolbox.testing.reports import junit_xml, response_figure, summary, table, table_md, write_outputs
from toolbox.testing.runs import oscillation_period, read_table, step_response, stimulus_function
from toolbox.testing.specs import TestSpec, accept_baselines, load_spec, passed, run_spec, select, spec_schema
from toolbox.testing.verdicts import REQUIREMENTS, StepResponse, Verdict, assert_step, check

__all__ = ["REQUIREMENTS", "StepResponse", "Verdict", "TestSpec", "step_response",
           "assert_step", "check", "load_spec", "run_spec", "junit_xml", "table",
           "assert_matches", "check_baseline", "compare_traces", "read_trace", "trace_text",
           "write_trace", "response_figure", "summary", "table_md", "write_outputs",
           "oscillation_period", "read_table", "stimulus_function", "accept_baselines", "passed",
           "select", "spec_schema"]
