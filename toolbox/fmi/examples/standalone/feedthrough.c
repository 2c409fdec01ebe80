/* Every input copied to the output of the same type: Float32, Float64, Int8
 * to UInt64, Boolean, String, Binary and Enumeration (FMI 3.0; the FMI 2.0
 * description declares the Real, Integer, Boolean, String and Enumeration
 * ones). */
#include <string.h>
#include "tb_model.h"

typedef struct {
    float f32_in, f32_out; double f64_in, f64_out;
    int8_t i8_in, i8_out; uint8_t u8_in, u8_out; int16_t i16_in, i16_out;
    uint16_t u16_in, u16_out; int32_t i32_in, i32_out; uint32_t u32_in, u32_out;
    int64_t i64_in, i64_out; uint64_t u64_in, u64_out; bool b_in, b_out;
    TbString s_in, s_out; TbBinary bin_in, bin_out; int64_t e_in, e_out;
    double tunable, fixed;
} Model;

const TbVar TB_VARS[] = {
    VAR(1, T_F32, f32_in, 1, -1, SET_ANY), VAR(2, T_F32, f32_out, 1, -1, SET_NO),
    VAR(3, T_F64, f64_in, 1, -1, SET_ANY), VAR(4, T_F64, f64_out, 1, -1, SET_NO),
    VAR(5, T_I8, i8_in, 1, -1, SET_DISCRETE), VAR(6, T_I8, i8_out, 1, -1, SET_NO),
    VAR(7, T_U8, u8_in, 1, -1, SET_DISCRETE), VAR(8, T_U8, u8_out, 1, -1, SET_NO),
    VAR(9, T_I16, i16_in, 1, -1, SET_DISCRETE), VAR(10, T_I16, i16_out, 1, -1, SET_NO),
    VAR(11, T_U16, u16_in, 1, -1, SET_DISCRETE), VAR(12, T_U16, u16_out, 1, -1, SET_NO),
    VAR(13, T_I32, i32_in, 1, -1, SET_DISCRETE), VAR(14, T_I32, i32_out, 1, -1, SET_NO),
    VAR(15, T_U32, u32_in, 1, -1, SET_DISCRETE), VAR(16, T_U32, u32_out, 1, -1, SET_NO),
    VAR(17, T_I64, i64_in, 1, -1, SET_DISCRETE), VAR(18, T_I64, i64_out, 1, -1, SET_NO),
    VAR(19, T_U64, u64_in, 1, -1, SET_DISCRETE), VAR(20, T_U64, u64_out, 1, -1, SET_NO),
    VAR(21, T_BOOL, b_in, 1, -1, SET_DISCRETE), VAR(22, T_BOOL, b_out, 1, -1, SET_NO),
    VAR(23, T_STR, s_in, 1, -1, SET_DISCRETE), VAR(24, T_STR, s_out, 1, -1, SET_NO),
    VAR(25, T_BIN, bin_in, 1, -1, SET_DISCRETE), VAR(26, T_BIN, bin_out, 1, -1, SET_NO),
    VAR(27, T_ENUM, e_in, 1, -1, SET_DISCRETE), VAR(28, T_ENUM, e_out, 1, -1, SET_NO),
    VAR(29, T_F64, tunable, 1, -1, SET_ANY), VAR(30, T_F64, fixed, 1, -1, SET_INIT),
};
MODEL_SIZE
const char *TB_TOKEN = "{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a04}";
const double TB_CS_STEP = 1.0;

#define M ((Model *)in->m)

void model_start(void *m) { Model *s = (Model *)m; s->e_in = 1; s->e_out = 1; s->fixed = 0; }
int model_init(Inst *in) { (void)in; return 0; }
void model_outputs(Inst *in) {
    Model *s = M;
    s->f32_out = s->f32_in; s->f64_out = s->f64_in; s->i8_out = s->i8_in; s->u8_out = s->u8_in;
    s->i16_out = s->i16_in; s->u16_out = s->u16_in; s->i32_out = s->i32_in;
    s->u32_out = s->u32_in; s->i64_out = s->i64_in; s->u64_out = s->u64_in; s->b_out = s->b_in;
    s->s_out = s->s_in; s->bin_out = s->bin_in; s->e_out = s->e_in;
}
