"""The one objective of both tuners: what a run costs.

``toolbox tune`` reads its weights from ``studies/tune.toml``
(:func:`toolbox.analysis.tuning.load_objective`), ``toolbox tune --loop``
from a loop file's ``[objective]``; both score every run with
:func:`run_terms`::

    J_run = itae_weight       * sum over the outputs of ITAE / |step|       (s^2)
          + effort_weight     * the model's control effort                   (N^2 s)
          + settling_weight   * sum of the settling times (the run's length
                                where an output never settles)               (s)
          + overshoot_weight  * sum of the overshoots beyond overshoot_limit (%)
          + saturation_weight * the time the inputs spent at a limit         (s)
          + penalty_weight    * sum of (worst / maximum - 1) over ``limits``
                                exceeded (the worst over the outputs)
          + failure_penalty   * the outputs that diverged or never reached 90 %

and, where ``failure_cost`` is given, a run that failed (an output that
diverged or never reached 90 %, a run that stopped, a cost that is not
finite) costs ``failure_cost`` instead. A term whose weight is zero adds
nothing; each file's defaults switch on its own terms (tune.toml: ITAE,
effort, the limits, a failure cost; a loop file: ITAE, overshoot beyond
5 %, a failure penalty per output).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Weights", "RunRecord", "run_terms", "LIMITED"]

#: the figures a maximum of ``limits`` may bound (the worst over a run's outputs)
LIMITED = ("overshoot_of_target_percent", "peak_tilt_rad", "time_in_saturation_s")


@dataclass(frozen=True)
class Weights:
    """The weights of the objective (see the module docs)."""

    itae_weight: float = 1.0
    effort_weight: float = 0.0
    settling_weight: float = 0.0
    overshoot_limit: float = 0.0
    overshoot_weight: float = 0.0
    saturation_weight: float = 0.0
    penalty_weight: float = 0.0
    limits: tuple = ()              # ((figure of LIMITED, maximum), ...)
    failure_penalty: float = 0.0
    failure_cost: float | None = None


@dataclass(frozen=True)
class RunRecord:
    """What the objective reads of one run: the step figures per output
    (:func:`toolbox.analysis.metrics.step_metrics`), the step's size per
    output, the run's status and length (s), the time each limited input
    spent at a limit (s) and a built-in model's own figures (the
    quad-rotor's ``control_effort_N2s``, ``peak_tilt_rad``,
    ``time_in_saturation_s``)."""

    figures: dict
    spans: dict
    status: str = "finished"
    duration: float = 0.0
    saturation_s: dict | None = None
    common: dict | None = None


def run_terms(run: RunRecord, w: Weights) -> dict:
    """The objective's terms of one run and their weighted sum, ``cost``."""
    common = run.common or {}
    bad = [o for o, f in run.figures.items() if f["diverged"] or not f["reached"]]
    good = [o for o in run.figures if o not in bad]
    itae = sum(run.figures[o]["itae"] / abs(run.spans[o]) for o in good)
    settling = sum(run.figures[o]["settling_to_target_s"]
                   if math.isfinite(run.figures[o]["settling_to_target_s"]) else run.duration
                   for o in good)
    excess = sum(max(0.0, run.figures[o]["overshoot_of_target_percent"] - w.overshoot_limit)
                 for o in good)
    worst = {"overshoot_of_target_percent": max(
        (f["overshoot_of_target_percent"] for f in run.figures.values()), default=0.0),
        **{k: common[k] for k in ("peak_tilt_rad", "time_in_saturation_s") if k in common}}
    penalty = sum(max(0.0, worst[k] / lim - 1.0) for k, lim in w.limits if k in worst)
    effort = common.get("control_effort_N2s", 0.0)
    saturation = sum((run.saturation_s or {}).values())
    cost = (w.itae_weight * itae + w.effort_weight * effort + w.settling_weight * settling
            + w.overshoot_weight * excess + w.saturation_weight * saturation
            + w.penalty_weight * penalty + w.failure_penalty * len(bad))
    failed = bool(bad) or run.status != "finished"
    if w.failure_cost is not None and (failed or not math.isfinite(cost)):
        cost = w.failure_cost
    return {"itae_s2": itae, "effort_N2s": effort, "settling_s": settling,
            "overshoot_beyond_limit_percent": excess, "saturation_s": saturation,
            "penalty": penalty, **worst, "failed_outputs": bad, "failed": failed, "cost": cost}
