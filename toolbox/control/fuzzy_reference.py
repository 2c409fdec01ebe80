"""The dissertation's fuzzy module built with scikit-fuzzy, as an
independent reference for tests and benchmarks (scikit-fuzzy is a test
dependency, imported only here)."""
from __future__ import annotations

import numpy as np

from toolbox.control.fuzzy import TABLE_4_1, TERMS

__all__ = ["skfuzzy_seed_simulation"]


def skfuzzy_seed_simulation(n_in: int = 6001, n_out: int = 2001, cache: bool = False):
    """A ``ControlSystemSimulation`` of the seed module: inputs ``e``, ``de``
    sampled with ``n_in`` points on [-1, 1] (6001 puts the peaks k/3 on the
    grid), output ``u`` with ``n_out`` points; inputs are clipped to the
    universe, as the toolbox's module does."""
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    ue, uo = np.linspace(-1, 1, n_in), np.linspace(-1, 1, n_out)
    e, de = ctrl.Antecedent(ue, "e"), ctrl.Antecedent(ue, "de")
    u = ctrl.Consequent(uo, "u", defuzzify_method="centroid")
    p = [k / 3 for k in range(-3, 4)]
    for var, uni, shoulder in ((e, ue, True), (de, ue, True), (u, uo, False)):
        for k, name in enumerate(TERMS):
            if k == 0:
                var[name] = (fuzz.trapmf(uni, [-2, -1.5, p[0], p[1]]) if shoulder
                             else fuzz.trimf(uni, [p[0], p[0], p[1]]))
            elif k == 6:
                var[name] = (fuzz.trapmf(uni, [p[5], p[6], 1.5, 2]) if shoulder
                             else fuzz.trimf(uni, [p[5], p[6], p[6]]))
            else:
                var[name] = fuzz.trimf(uni, [p[k - 1], p[k], p[k + 1]])
    rules = [ctrl.Rule(e[TERMS[i]] & de[TERMS[j]], u[TABLE_4_1[i][j]])
             for i in range(7) for j in range(7)]
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), clip_to_bounds=True,
                                        cache=cache)
