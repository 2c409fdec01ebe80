"""The bare FMPy side of the benchmarks: an FMI 2.0 instance opened,
initialised and freed by hand (FMPy's ``FMU2Slave``, or ``FMU2Model`` in
continuous-time mode), for the hand-written loops the master is measured
against. Imported by the benchmark scripts of this folder."""
from __future__ import annotations

import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave


def open_fmu(path: Path, model_exchange: bool = False):
    """``(instance, value references by name, folder, model description)``
    of ``path``, initialised (model exchange: its initial event iteration
    done, in continuous-time mode)."""
    md = read_model_description(str(path))
    folder = extract(str(path))
    iface, cls = (md.modelExchange, FMU2Model) if model_exchange else (md.coSimulation,
                                                                        FMU2Slave)
    f = cls(guid=md.guid, unzipDirectory=folder, modelIdentifier=iface.modelIdentifier,
            instanceName=Path(path).stem)
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    if model_exchange:
        while f.newDiscreteStates()[0]:
            pass
        f.enterContinuousTimeMode()
    return f, {v.name: v.valueReference for v in md.modelVariables}, folder, md


def close_fmu(f, folder) -> None:
    f.terminate()
    f.freeInstance()
    shutil.rmtree(folder, ignore_errors=True)
