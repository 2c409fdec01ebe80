/* Reads its output from a file the FMU ships: resources/y.txt holds an
 * integer, read at the end of initialisation (as FMUs load tables). */
#include "tb_model.h"

typedef struct { int32_t y; } Model;

const TbVar TB_VARS[] = { VAR(1, T_I32, y, 1, -1, SET_NO) };
MODEL_SIZE
const char *TB_TOKEN = "{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a06}";
const double TB_CS_STEP = 1.0;

#define M ((Model *)in->m)

void model_start(void *m) { ((Model *)m)->y = 0; }
int model_init(Inst *in) {
    char path[1200];
    snprintf(path, sizeof path, "%sy.txt", in->resources);
    FILE *f = fopen(path, "r");
    if (!f) { snprintf(in->msg, sizeof in->msg, "cannot open %.200s", path); return 3; }
    int ok = fscanf(f, "%d", &M->y) == 1;
    fclose(f);
    if (!ok) { snprintf(in->msg, sizeof in->msg, "%.200s holds no integer", path); return 3; }
    return 0;
}
