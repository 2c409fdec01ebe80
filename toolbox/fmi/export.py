"""Export a :class:`~toolbox.plants.CasadiModel` as a native FMU.

The RK4 step (``substeps`` RK4 steps per communication step, the same
Function the :class:`~toolbox.plants.CasadiBlock` evaluates), the outputs,
the derivatives and their Jacobian are turned into C by CasADi's code
generator; a short glue file maps them onto the toolbox's one FMI wrapper
family (``toolbox/fmi/c``, :mod:`toolbox.fmi.build`: the RK4 step is its
co-simulation hook ``model_do_step``), and gcc compiles the lot. The FMU
needs no Python to run.

Variables of the FMU, with FMI structured names:

- inputs: each input group element, ``F[0]`` ... (units from the model);
- outputs: each output group element, ``pos[0]`` ...; ``ModelStructure``
  declares the inputs each output depends on, from the sparsity of
  ``jacobian(h, u)``;
- tunable parameters: the model parameters;
- locals: the states, ``state.x`` ... with their start values (settable
  before initialisation).
"""
from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np

from toolbox.core.casadi_model import CasadiModel, rk4_step
from toolbox.errors import FmuError
from toolbox.fmi.build import FmuSpec, Variable, build_fmu

__all__ = ["export_fmu", "fmu_spec"]


def _element_names(group) -> list[str]:
    return [group.name] if group.size == 1 else [f"{group.name}[{i}]" for i in range(group.size)]


def fmu_spec(model: CasadiModel, *, substeps: int = 10, step_size: float = 1e-3,
             stop_time: float = 10.0, x0=None, model_exchange: bool = False) -> FmuSpec:
    """The :class:`FmuSpec` (variables and C code) of ``model``;
    ``model_exchange``: also model exchange (the derivatives
    ``der(state.x)`` as variables, a continuous model only)."""
    if model_exchange and model.discrete:
        raise FmuError(f"model '{model.name}' is sampled (every {model.sample_period:g} s): "
                       "it has no derivatives for model exchange; export it as co-simulation")
    xs = model._vector(x0, model.states, "x") if x0 is not None else model.x_start()
    p = model.p_values()
    if not np.all(np.isfinite(xs)):
        raise FmuError(f"model '{model.name}': the initial state is not finite")
    variables: list[Variable] = []
    for g in model.states:
        for scalar in g.names:
            variables.append(Variable(f"state.{scalar.replace('[', '_').replace(']', '')}",
                                      causality="local", start=float(xs[len(variables)]),
                                      unit=g.unit, description=f"state {scalar}: {g.doc}",
                                      variability="discrete" if model.discrete
                                      else "continuous"))
    input_names = []
    for g in model.inputs:
        start = g.start if g.start is not None else np.zeros(g.size)
        for k, n in enumerate(_element_names(g)):
            input_names.append(n)
            variables.append(Variable(n, causality="input", start=float(start[k]), unit=g.unit,
                                      description=f"{g.names[k]}: {g.doc}"))
    for q, value in zip(model.params, p):
        if not math.isfinite(value):
            raise FmuError(f"parameter '{q.name}' = {value!r} is not finite; give a finite value")
        variables.append(Variable(q.name, causality="parameter", start=float(value), unit=q.unit,
                                  description=q.doc))
    deps = model.output_depends_on_input()
    row = 0
    for g in model.outputs:
        for k, n in enumerate(_element_names(g)):
            variables.append(Variable(n, causality="output", unit=g.unit,
                                      description=f"{g.names[k]}: {g.doc}",
                                      depends_on=tuple(input_names[j] for j in
                                                       np.flatnonzero(deps[row]))))
            row += 1
    state_vars = [v.name for v in variables if v.causality == "local"]
    if model_exchange:
        for name in state_vars:
            state = next(v for v in variables if v.name == name)
            variables.append(Variable(f"der({name})", causality="local", unit=(
                f"{state.unit}/s" if state.unit else "1/s"), description=f"derivative of {name}",
                derivative_of=name))
    step = rk4_step(model, substeps)
    tb_step = ca.Function("tb_step", step.sx_in(), step.call(step.sx_in()))
    tb_out = ca.Function("tb_out", [model.x, model.u, model.p],
                         [model.h, model.f] if model_exchange else [model.h])
    cg = ca.CodeGenerator("tb_casadi.c", {"with_header": False})
    cg.add(tb_step)
    cg.add(tb_out)
    if model_exchange:      # d[outputs; derivatives] / d[states; inputs], dense
        xu = ca.vertcat(model.x, model.u)
        tb_jac = ca.Function("tb_jac", [model.x, model.u, model.p],
                             [ca.densify(ca.jacobian(ca.vertcat(model.h, model.f), xu))])
        cg.add(tb_jac)
    nx, nu, npar = model.nx, model.nu, len(model.params)

    def sizes(f):
        return f.sz_arg(), f.sz_res(), f.sz_iw() + 1, f.sz_w() + 1

    sa, sr, si, sw = sizes(tb_step)
    oa, orr, oi, ow = sizes(tb_out)
    state_names = ", ".join(f'"{n}"' for n in model.state_names)
    glue = f"""
/* ---- glue between the CasADi functions above and tb_model.h ---- */
#include <math.h>
#include <string.h>
#include "model_config.h"

/* indices in r: states, inputs, parameters, outputs (then the derivatives) */
#define TB_NX {nx}
#define TB_X0 0
#define TB_U0 {nx}
#define TB_P0 {nx + nu}
#define TB_Y0 {nx + nu + npar}
#define TB_SAMPLE_PERIOD {repr(float(model.sample_period or 0.0))}
static const char *TB_STATE_NAMES[TB_NX > 0 ? TB_NX : 1] = {{{state_names or '""'}}};

int model_init(Inst *in) {{
    for (int i = 0; i < TB_NX; i++) {{
        if (!isfinite(M->r[TB_X0 + i])) {{
            snprintf(in->msg, sizeof in->msg, "initial state %s is not finite",
                     TB_STATE_NAMES[i]);
            return 1;
        }}
    }}
    return 0;
}}

/* the outputs (and, for model exchange, the derivatives) from x, u, p */
void model_outputs(Inst *in) {{
    const casadi_real *arg[{oa}];
    casadi_real *res[{orr}];
    casadi_int iw[{oi}];
    casadi_real w[{ow}];
    arg[0] = &M->r[TB_X0]; arg[1] = &M->r[TB_U0]; arg[2] = &M->r[TB_P0];
    res[0] = &M->r[TB_Y0];
    if ({orr} > 1) res[{orr} > 1 ? 1 : 0] = &M->r[TB_Y0 + {model.ny}];  /* derivatives (ME) */
    tb_out(arg, res, iw, w, 0);
}}

/* one RK4 step of h (s), the step Function of the CasADi model */
static int tb_one_step(Inst *in, double h) {{
    const casadi_real *arg[{sa}];
    casadi_real *res[{sr}];
    casadi_int iw[{si}];
    casadi_real w[{sw}];
    casadi_real xn[TB_NX > 0 ? TB_NX : 1];
    casadi_real dt = h;
    arg[0] = &M->r[TB_X0]; arg[1] = &M->r[TB_U0]; arg[2] = &M->r[TB_P0]; arg[3] = &dt;
    res[0] = xn;
    if (tb_step(arg, res, iw, w, 0)) {{
        snprintf(in->msg, sizeof in->msg, "the RK4 step failed");
        return TB_ERROR;
    }}
    for (int i = 0; i < TB_NX; i++) {{
        if (!isfinite(xn[i])) {{
            snprintf(in->msg, sizeof in->msg,
                     "state %s became non-finite in the step from t = %g s", TB_STATE_NAMES[i],
                     in->time);
            return TB_ERROR;
        }}
    }}
    for (int i = 0; i < TB_NX; i++) M->r[TB_X0 + i] = xn[i];
    return TB_OK;
}}

/* the co-simulation step (the wrapper's hook): {substeps} RK4 steps, or one
 * update per sample period of a sampled model */
int model_do_step(Inst *in, double h) {{
    int n_updates = 1;
    if (TB_SAMPLE_PERIOD > 0) {{
        double q = h / TB_SAMPLE_PERIOD;
        n_updates = (int)floor(q + 0.5);
        if (n_updates < 1 || fabs(q - n_updates) > 1e-9 * (q > 1 ? q : 1)) {{
            snprintf(in->msg, sizeof in->msg,
                     "this FMU is sampled every %g s: the communication step %g s must be a "
                     "whole multiple of it", TB_SAMPLE_PERIOD, h);
            return TB_ERROR;
        }}
    }}
    for (int k = 0; k < n_updates; k++) {{
        int s = tb_one_step(in, TB_SAMPLE_PERIOD > 0 ? TB_SAMPLE_PERIOD : h);
        if (s != TB_OK) return s;
    }}
    return TB_OK;
}}
"""
    if model_exchange:
        ja, jr, ji, jw = sizes(tb_jac)
        nrow, ncol = model.ny + nx, nx + nu
        glue += f"""
/* model exchange: the states are the first reals, their derivatives follow
 * the outputs */
size_t model_nx(Inst *in) {{ (void)in; return TB_NX; }}
void model_get_x(Inst *in, double *x) {{ memcpy(x, &M->r[TB_X0], sizeof(double) * TB_NX); }}
void model_set_x(Inst *in, const double *x) {{ memcpy(&M->r[TB_X0], x, sizeof(double) * TB_NX); }}
void model_derivatives(Inst *in, double *dx) {{
    model_outputs(in);
    memcpy(dx, &M->r[TB_Y0 + {model.ny}], sizeof(double) * TB_NX);
}}

/* directional derivatives: unknowns are outputs and derivatives, knowns
 * states and inputs (value references TB_VR_R(index)); the dense Jacobian
 * of CasADi, column-major */
int model_directional(Inst *in, const unsigned *unknowns, size_t n_unknown,
                      const unsigned *knowns, size_t n_known, const double *seed,
                      double *out) {{
    casadi_real J[{nrow * ncol if nrow * ncol else 1}];
    const casadi_real *arg[{ja}];
    casadi_real *res[{jr}];
    casadi_int iw[{ji}];
    casadi_real w[{jw}];
    arg[0] = &M->r[TB_X0]; arg[1] = &M->r[TB_U0]; arg[2] = &M->r[TB_P0];
    res[0] = J;
    if (tb_jac(arg, res, iw, w, 0)) {{
        snprintf(in->msg, sizeof in->msg, "evaluating the Jacobian failed");
        return 1;
    }}
    for (size_t r = 0; r < n_unknown; r++) {{
        long row = (long)unknowns[r] - (long)TB_VR_R(TB_Y0);
        if (row < 0 || row >= {nrow}) {{
            snprintf(in->msg, sizeof in->msg, "value reference %u is not an output or "
                     "a derivative", unknowns[r]);
            return 1;
        }}
        out[r] = 0.0;
        for (size_t k = 0; k < n_known; k++) {{
            long col = (long)knowns[k] - (long)TB_VR_R(TB_X0);
            if (col < 0 || col >= {ncol}) {{
                snprintf(in->msg, sizeof in->msg, "value reference %u is not a state "
                         "or an input", knowns[k]);
                return 1;
            }}
            out[r] += J[col * {nrow} + row] * seed[k];
        }}
    }}
    return 0;
}}
"""
    code = cg.dump() + glue
    if model.discrete:
        step_size = model.sample_period
    return FmuSpec(model.name, variables, code, description=model.description or model.name,
                   stop_time=float(stop_time), step_size=float(step_size),
                   generation_tool=f"toolbox (CasADi {ca.__version__} code generation)",
                   cflags=("-O2", "-fno-fast-math"), model_exchange=model_exchange,
                   variable_step=not model.discrete)


def export_fmu(model: CasadiModel, path, fmi_version: int = 2, *, substeps: int = 10,
               step_size: float = 1e-3, stop_time: float = 10.0, x0=None,
               cc: str | None = None, model_exchange: bool = False) -> Path:
    """Write ``model`` as an FMI 2.0 (or 3.0) FMU to ``path``: co-simulation,
    and model exchange with ``model_exchange=True``.

    The FMU advances by ``substeps`` RK4 steps per communication step, like
    ``CasadiBlock(model, substeps=substeps)``; ``step_size`` and
    ``stop_time`` (s) form its default experiment. ``model_exchange=True``
    (a continuous model): the FMU offers model exchange too, its
    derivatives ``der(state.x)`` from the CasADi model's ``f``, for a tool
    that integrates the plant with its own solver (and for
    :func:`toolbox.fmi.linearize.linearize_fmu`).
    """
    spec = fmu_spec(model, substeps=substeps, step_size=step_size, stop_time=stop_time, x0=x0,
                    model_exchange=model_exchange)
    return build_fmu(spec, path, fmi_version=fmi_version, cc=cc)
