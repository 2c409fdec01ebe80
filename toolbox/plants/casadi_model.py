"""The CasADi model machinery lives in :mod:`toolbox.core.casadi_model` (it is
used by control, export and fusion, not only by plants); this name stays for
code written against it."""
from toolbox.core.casadi_model import *  # noqa: F401,F403
from toolbox.core.casadi_model import CasadiBlock, CasadiModel, Group, ModelBuilder, ParamSpec, rk4_step  # noqa: F401
