/* The interface between a standalone example model and the generic FMI 2.0 /
 * FMI 3.0 wrappers (tb_fmi2.c, tb_fmi3.c), which give every model both
 * interfaces: model exchange, and co-simulation by an internal fixed-step
 * explicit Euler solver with time and state events.
 *
 * A model declares its variables in a table (value reference, type, offset in
 * its own struct, element count, when it may be set), and implements the
 * model_* functions. Its hand-written modelDescription.xml must agree with the
 * table: these FMUs stand for FMUs built by other tools.
 */
#ifndef TB_STANDALONE_H
#define TB_STANDALONE_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>
#include <stdio.h>

typedef enum { T_F64, T_F32, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64,
               T_BOOL, T_STR, T_BIN, T_ENUM } TbType;
/* when a variable may be set: never, before the end of initialisation, always,
 * in any mode but continuous time (a discrete input: event mode in model
 * exchange), only in configuration mode (an FMI 3 structural parameter) */
enum { SET_NO = 0, SET_INIT = 1, SET_ANY = 2, SET_DISCRETE = 3, SET_CONFIG = 4 };
/* the mode a set happens in, as tb_check sees it */
enum { TB_MODE_SETUP = 0, TB_MODE_RUN = 1, TB_MODE_CONT = 2, TB_MODE_CONFIG = 3 };

#define TB_STR_LEN 256
#define TB_BIN_LEN 256
#define TB_MAX_X 64
#define TB_MAX_Z 16
#define TB_TIME_VR 0u           /* the independent variable */

typedef struct { char s[TB_STR_LEN]; } TbString;
typedef struct { size_t size; uint8_t data[TB_BIN_LEN]; } TbBinary;

typedef struct {
    unsigned vr;
    TbType type;        /* T_ENUM is stored as int64_t */
    size_t offset;      /* of the first element in the model's struct */
    size_t max_count;   /* elements reserved there */
    int count_vr;       /* -1: max_count elements; else the integer variable holding the count */
    int settable;
} TbVar;

typedef struct Inst {
    double time;                /* s */
    void *m;                    /* the model's struct */
    int next_event_defined;
    double next_event;          /* s */
    int terminate;              /* set by a model function: the simulation must end */
    int values_changed;         /* continuous states changed at the last event */
    int outputs_stale;
    char msg[256];
    char resources[1024];       /* the FMU's resources/ folder, a path ending in '/' */
} Inst;

extern const TbVar TB_VARS[];
extern const size_t TB_NVARS;
extern const size_t TB_MODEL_SIZE;
extern const char *TB_TOKEN;    /* GUID / instantiation token */
extern const double TB_CS_STEP; /* largest internal step of co-simulation, s */

/* a model defines model_start and model_init; the others have defaults for a
 * model without states, indicators or events (tb_common.c) */
void model_start(void *m);                      /* start values */
int model_init(Inst *in);                       /* end of initialisation (first time event) */
void model_outputs(Inst *in);                   /* outputs from time, states and inputs */
size_t model_nx(Inst *in);
size_t model_nz(Inst *in);
void model_get_x(Inst *in, double *x);
void model_set_x(Inst *in, const double *x);
void model_derivatives(Inst *in, double *dx);
void model_indicators(Inst *in, double *z);
int model_event(Inst *in);                      /* discrete update at an event; 0 = ok */
int model_step_event(Inst *in);                 /* 1: completedIntegratorStep asks for an event */
/* directional derivatives: out = d unknowns / d knowns . seed, the values of
 * the variables concatenated (arrays element by element); 0 = ok, 1 = error
 * (in->msg says why), -1 = the model does not provide them (the default) */
/* directional derivatives from a model's Jacobian entries: out = J . seed with
 * jac(in, row vr, col vr, &d) giving one entry (0 = ok); for model_directional */
typedef int (*TbJacobian)(Inst *in, unsigned row, unsigned col, double *d);
int tb_directional(Inst *in, TbJacobian jac, const unsigned *unknowns, size_t nu,
                   const unsigned *knowns, size_t nk, const double *seed, double *out);
int model_directional(Inst *in, const unsigned *unknowns, size_t nu, const unsigned *knowns,
                      size_t nk, const double *seed, double *out);

#define VAR(vr, type, field, count, count_vr, settable) \
    {vr, type, offsetof(Model, field), count, count_vr, settable}
#define MODEL_SIZE const size_t TB_MODEL_SIZE = sizeof(Model); \
    const size_t TB_NVARS = sizeof(TB_VARS) / sizeof(TB_VARS[0]);

#endif
