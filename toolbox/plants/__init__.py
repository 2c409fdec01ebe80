"""Plants: CasADi models as blocks, the built-in models (the quad-rotor of
chapter 3, the DC motor) in :data:`MODELS`, and the ways to run a model
(:data:`PLANTS`: ``native``, ``fmu``)."""
from toolbox.core.casadi_model import CasadiBlock, CasadiModel, ModelBuilder, rk4_step
from toolbox.plants import dc_motor as _dc_motor
from toolbox.plants import quadrotor as _quadrotor
from toolbox.plants.dc_motor import dc_motor
from toolbox.plants.models import MODELS, ModelKind, Variant, model_kind, register_model
from toolbox.plants.quadrotor import build_model, hover, quadrotor_block
from toolbox.plants.registry import PLANTS, PlantKind, make_plant, register_plant
from toolbox.plants.vehicle import load_parameters

register_model(_quadrotor.model_kind())
register_model(_dc_motor.model_kind())

__all__ = ["CasadiBlock", "CasadiModel", "ModelBuilder", "rk4_step", "build_model", "hover",
           "quadrotor_block", "dc_motor", "MODELS", "ModelKind", "Variant", "model_kind",
           "register_model", "load_parameters", "PLANTS", "PlantKind", "make_plant", "register_plant"]
