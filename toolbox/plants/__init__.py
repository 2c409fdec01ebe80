"""Plants: CasADi models as blocks, and the quad-rotor of chapter 3."""
from toolbox.plants.casadi_model import CasadiBlock, CasadiModel, ModelBuilder, rk4_step
from toolbox.plants.quadrotor import build_model, hover, quadrotor_block

__all__ = ["CasadiBlock", "CasadiModel", "ModelBuilder", "rk4_step", "build_model", "hover",
           "quadrotor_block"]
