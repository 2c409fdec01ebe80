/* The interface between a model and the toolbox's FMI wrappers.
 *
 * A model is a C file that includes this header and defines the four
 * model_* functions below. Its variables live in three arrays of the
 * instance: r (Float64/Real), i (Int32/Integer) and b (Boolean); the
 * generated "model_config.h" gives their sizes, start values and the index
 * macros V_<name>. Value references are unique across all variables:
 * reals first, then integers, then booleans.
 */
#ifndef TOOLBOX_FMU_MODEL_H
#define TOOLBOX_FMU_MODEL_H

#include <stddef.h>
#include <stdio.h>
#include "model_config.h"

#define TB_OK 0
#define TB_WARNING 1
#define TB_DISCARD 2
#define TB_ERROR 3

typedef struct ModelInstance {
    double r[NR > 0 ? NR : 1];
    int i[NI > 0 ? NI : 1];
    int b[NB > 0 ? NB : 1];
    double time;            /* s */
    int dirty;              /* inputs or parameters changed since the outputs */
    double work[NWORK > 0 ? NWORK : 1];   /* model scratch space */
    char message[256];      /* set by a model function that fails */
} ModelInstance;

/* After start values and parameters are set, at the end of initialisation. */
int model_initialize(ModelInstance *m);
/* Compute the outputs (and any variable derived from the state and inputs). */
int model_outputs(ModelInstance *m);
/* Advance the state from m->time to m->time + h with the inputs held. */
int model_do_step(ModelInstance *m, double h);
/* Called once per instance before freeing; may be empty. */
void model_terminate(ModelInstance *m);
#ifdef TB_ME
/* Model exchange: out = d unknowns / d knowns . seed (value references of
 * outputs or derivatives, and of states or inputs). */
int model_directional(ModelInstance *m, const unsigned *unknowns, size_t n_unknown,
                      const unsigned *knowns, size_t n_known, const double *seed,
                      double *out);
#endif

#endif
