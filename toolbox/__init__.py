"""toolbox: co-simulation toolbox for designing and comparing controllers of a
VTOL quad-rotor, built on FMI.

The core (ports, blocks, diagrams, the fixed-step master and results) lives in
:mod:`toolbox.core`; FMU import in :mod:`toolbox.fmi`.
"""
__all__ = ["Block", "Diagram", "Master", "Param", "Port", "Result"]
__version__ = "0.1.0"


def __getattr__(name):
    # the core is imported when first used, so that `import toolbox` (and the
    # `toolbox` command's start-up, before it handles Ctrl-C) stays light
    if name in __all__:
        import toolbox.core as core

        value = getattr(core, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'toolbox' has no attribute {name!r}")
