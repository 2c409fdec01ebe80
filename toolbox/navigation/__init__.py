"""Path planning (chapter 2): geometry, the 2D limit-cycle method, the 3D
planner with ray tracing, and dynamic obstacles with the rules of the air."""
from toolbox.navigation.dynamic import MovingSphere, first_contact, plan_path
from toolbox.navigation.extended import plan_extended
from toolbox.navigation.geometry import Box, Capsule, Cylinder, GeometryError, Sphere
from toolbox.navigation.limit_cycle import PlanningError, plan_2d
from toolbox.navigation.planner import Path, plan_static

__all__ = ["Box", "Capsule", "Cylinder", "Sphere", "MovingSphere", "Path", "plan_path",
           "plan_static", "plan_2d", "plan_extended", "first_contact", "PlanningError",
           "GeometryError"]
