"""Fuzzy logic: a general engine, its file formats, and the dissertation's module.

:class:`FuzzySystem` holds any fuzzy system an engineer brings: any number
of input and output variables, every membership function of MATLAB and
fuzzylite (:mod:`~toolbox.control.fuzzy.terms`), rules as expression trees
with hedges, weights and several conclusions, one or more rule blocks with
their T-norms, S-norms and activation methods, and Mamdani, Larsen,
Takagi-Sugeno, Tsukamoto or hybrid outputs. It evaluates in three named
semantics (``mode="exact"``, ``"matlab"``, ``"fuzzylite"``), vectorised in
numpy, and gives the same computation as a CasADi expression. Files:
``FuzzySystem.from_file("tipper.fis")`` / ``to_file`` for MATLAB FIS,
fuzzylite FLL and IEC 61131-7 FCL.

The dissertation's module (chapter 4: seven triangles, Table 4.1, Mamdani
max-min, centroid) is one instance: :func:`seed_system`. Its fast form,
:class:`MamdaniModule` (two inputs, closed-form centroid from the active
sets), is what the nine-module controller calls, and the engine chooses it
itself for a system of that shape.
"""
from toolbox.control.fuzzy.module import (
    MF,
    TABLE_4_1,
    TERMS,
    FuzzyError,
    MamdaniModule,
    RuleBase,
    Variable,
    left_shoulder,
    module_from_system,
    module_system,
    right_shoulder,
    seed_module,
    seed_system,
    trapezoid,
    triangle,
)
from toolbox.control.fuzzy.rules import Activation, And, Conclusion, Not, Or, Prop, Rule, RuleBlock
from toolbox.control.fuzzy.system import MODES, Defuzzifier, FuzzySystem, InputVariable, OutputVariable
from toolbox.control.fuzzy.terms import make_term

__all__ = ["FuzzySystem", "InputVariable", "OutputVariable", "Defuzzifier", "RuleBlock", "Rule",
           "Prop", "And", "Or", "Not", "Conclusion", "Activation", "MODES", "make_term",
           "FuzzyError", "MF", "triangle", "trapezoid", "left_shoulder", "right_shoulder",
           "Variable", "RuleBase", "MamdaniModule", "seed_module", "seed_system",
           "module_system", "module_from_system", "TERMS", "TABLE_4_1"]


def __getattr__(name):
    # names of the module's internals that older code and benchmarks import
    from toolbox.control.fuzzy import module

    if hasattr(module, name):
        return getattr(module, name)
    raise AttributeError(name)
