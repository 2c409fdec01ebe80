/* A stair: `counter` starts at 1 and grows by one at a time event every
 * second; when it reaches 10 (t = 9 s) the model asks to end the simulation. */
#include <math.h>
#include "tb_model.h"

typedef struct { int32_t counter; double next_tick; } Model;

const TbVar TB_VARS[] = { VAR(1, T_I32, counter, 1, -1, SET_NO) };
MODEL_SIZE
const char *TB_TOKEN = "{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a03}";
const double TB_CS_STEP = 1e-2;

#define M ((Model *)in->m)

void model_start(void *m) { ((Model *)m)->counter = 1; }
int model_init(Inst *in) {
    M->next_tick = in->time + 1.0;
    in->next_event_defined = 1;
    in->next_event = M->next_tick;
    return 0;
}
int model_event(Inst *in) {
    if (in->time >= M->next_tick - 1e-9 * (1.0 + fabs(in->time))) {
        M->counter += 1;
        M->next_tick += 1.0;
    }
    if (M->counter >= 10) in->terminate = 1;
    in->next_event_defined = 1;
    in->next_event = M->next_tick;
    return 0;
}
