/* y = t; from crash_time on, doStep takes the process down: mode 1 writes
 * through a null pointer (SIGSEGV), 2 calls abort(), 3 calls exit(3), 4 loops
 * for ever. For the isolation tests: never load it in a process you need. */
#include <stdlib.h>
#include "model_config.h"

void model_outputs(Inst *in) { M->r[V_y] = in->time; }
int model_do_step(Inst *in, double h) {
    (void)h;
    if (in->time >= M->r[V_crash_time] - 1e-12) {
        switch (M->i[V_mode]) {
        case 1: *(volatile int *)0 = 1; break;
        case 2: abort();
        case 3: exit(3);
        case 4: for (volatile int spin = 1; spin;) {} break;
        default: break;
        }
    }
    return TB_OK;
}
