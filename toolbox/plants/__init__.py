"""Plants: CasADi models as blocks, the quad-rotor of chapter 3, and the
plant registry (``native``, ``fmu``)."""
from toolbox.core.casadi_model import CasadiBlock, CasadiModel, ModelBuilder, rk4_step
from toolbox.plants.quadrotor import build_model, hover, quadrotor_block
from toolbox.plants.registry import PLANTS, PlantKind, make_plant, register_plant

__all__ = ["CasadiBlock", "CasadiModel", "ModelBuilder", "rk4_step", "build_model", "hover",
           "quadrotor_block", "PLANTS", "PlantKind", "make_plant", "register_plant"]
