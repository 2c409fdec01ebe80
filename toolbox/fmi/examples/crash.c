/* y = t; from crash_time on, doStep takes the process down: mode 1 writes
 * through a null pointer (SIGSEGV), 2 calls abort(), 3 calls exit(3), 4 loops
 * for ever. For the isolation tests: never load it in a process you need. */
#include <stdlib.h>
#include "fmu_model.h"

int model_initialize(ModelInstance *m) { (void)m; return TB_OK; }
int model_outputs(ModelInstance *m) { m->r[V_y] = m->time; return TB_OK; }
int model_do_step(ModelInstance *m, double h) {
    (void)h;
    if (m->time >= m->r[V_crash_time] - 1e-12) {
        switch (m->i[V_mode]) {
        case 1: *(volatile int *)0 = 1; break;
        case 2: abort();
        case 3: exit(3);
        case 4: for (volatile int spin = 1; spin;) {} break;
        default: break;
        }
    }
    return TB_OK;
}
void model_terminate(ModelInstance *m) { (void)m; }
