/* The compiled co-simulation loop of toolbox.core.compiled: FMU blocks
 * (FMI 2 and FMI 3 co-simulation; float, integer and boolean ports) and the master's fused group
 * of CasADi blocks (its generated functions) stepped by a table of
 * operations the master prepares once per run, with the FMI functions
 * called through the pointers of the FMUs the master has already loaded.
 *
 * One call runs up to `rows` communication steps exactly as the master's
 * Python loop does: at step k (t = t0 + k h) the evaluation operations of
 * every block whose ratio divides k (set the inputs of a direct-feedthrough
 * FMU, get its outputs), the recorded signals written as row j of the
 * chunk, then (unless k is the last step) the advance operations (set the
 * inputs, doStep over ratio * h). With Jacobi the inputs are read from the
 * values at the start of the step. A status the loop does not pass over
 * (above warning, a discard, a terminate or early-return flag) returns at
 * once, naming the operation, so that the master reports it as the block
 * would.
 *
 * A model-exchange FMU advances by TB_INTEGRATE: the master's fixed-step
 * solvers (forward Euler, or classic RK4) over `substeps` steps of the
 * communication step, the FMI calls and the arithmetic in the order and
 * form of FmuBlock._integrate: steps end at time events, state events are
 * seen as sign changes of the event indicators, completedIntegratorStep is
 * called where the FMU needs it. At an event (or a terminate request) the
 * operation stops with TB_EVENT and says where (the time, the substep, what
 * happened), and the block handles it and ends the step in Python.
 *
 * An algebraic loop (toolbox.core.algebraic) is its members' evaluation
 * operations between TB_LOOP and TB_ITER: TB_LOOP takes the tear signals'
 * values as the first guess, TB_ITER compares what the pass wrote there and
 * either goes on (converged), or sets the next guess (fixed point; Newton
 * through one pass per column of the forward-difference Jacobian, then a
 * Gaussian elimination with partial pivoting) and jumps back to the first
 * member. The arithmetic is Solver's, operation for operation (no fused
 * multiply-add), so the iterates are the Python loop's bitwise. A loop that
 * does not converge stops there (TB_NOT_CONVERGED, TB_SINGULAR,
 * TB_NOT_FINITE) with its residual in the work area.
 *
 * Signals and crashes. tb_arm puts a handler in front of SIGINT's and
 * SIGTERM's (Python's, which it calls in turn): it raises a flag that
 * tb_run reads at every step, returning at that step's start, so that
 * Python's handler runs at once instead of after the chunk. tb_arm_crash
 * puts one in front of SIGSEGV, SIGBUS, SIGFPE, SIGILL and SIGABRT that
 * writes one line naming what was running (tb_doing: an FMU and its
 * block; the loop says it before each FMU call) and hands the signal on
 * (to faulthandler, which prints the Python traceback, or the default).
 */
#define _XOPEN_SOURCE 700
#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <string.h>
#include <unistd.h>

/* --------------------------------------------------------------- signals */
static volatile sig_atomic_t tb_stop = 0;
static const int tb_ending[2] = {SIGINT, SIGTERM};
static struct sigaction tb_prev_end[2];

static void tb_pass_on(int sig, const struct sigaction *prev, siginfo_t *si, void *uc)
{
    if (prev->sa_flags & SA_SIGINFO) {
        if (prev->sa_sigaction != NULL)
            prev->sa_sigaction(sig, si, uc);
    } else if (prev->sa_handler == SIG_DFL) {
        sigaction(sig, prev, NULL);          /* the default action, as if we were not here */
        raise(sig);
    } else if (prev->sa_handler != SIG_IGN && prev->sa_handler != NULL) {
        prev->sa_handler(sig);
    }
}

static void tb_on_ending(int sig, siginfo_t *si, void *uc)
{
    tb_stop = 1;
    tb_pass_on(sig, &tb_prev_end[sig == SIGINT ? 0 : 1], si, uc);
}

static void tb_front(const int *sigs, struct sigaction *prev, int n,
                     void (*fn)(int, siginfo_t *, void *))
{
    for (int i = 0; i < n; i++) {
        struct sigaction cur, sa;
        if (sigaction(sigs[i], NULL, &cur) != 0)
            continue;
        if ((cur.sa_flags & SA_SIGINFO) && cur.sa_sigaction == fn)
            continue;                        /* in front already */
        if (!(cur.sa_flags & SA_SIGINFO) && cur.sa_handler == SIG_IGN)
            continue;                        /* ignored stays ignored */
        prev[i] = cur;
        memset(&sa, 0, sizeof sa);
        sa.sa_sigaction = fn;
        sa.sa_flags = SA_SIGINFO | SA_ONSTACK;
        sigemptyset(&sa.sa_mask);
        sigaction(sigs[i], &sa, NULL);
    }
}

/* in front of SIGINT's and SIGTERM's handlers (again, if Python replaced it) */
void tb_arm(void) { tb_front(tb_ending, tb_prev_end, 2, tb_on_ending); }

static const char *volatile tb_who = NULL;
static const int tb_fatal[5] = {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT};
static const char *const tb_fatal_name[5] = {"SIGSEGV", "SIGBUS", "SIGFPE", "SIGILL", "SIGABRT"};
static struct sigaction tb_prev_fatal[5];

/* what runs now, for the crash line: the text is copied (into the buffer the
 * handler does not read, then the pointer swapped), so that it stays valid
 * however soon the caller frees its own; the compiled loop sets tb_who itself
 * to texts of its plan, which live as long as it runs */
static char tb_said[2][512];
static int tb_side = 0;

void tb_doing(const char *who)
{
    if (who == NULL) {
        tb_who = NULL;
        return;
    }
    tb_side ^= 1;
    char *to = tb_said[tb_side];
    size_t n = strlen(who);
    if (n > sizeof tb_said[0] - 1)
        n = sizeof tb_said[0] - 1;
    memcpy(to, who, n);
    to[n] = '\0';
    tb_who = to;
}
const char *tb_now(void) { return tb_who; }

static void tb_say(const char *text) { (void)!write(2, text, strlen(text)); }

static void tb_on_fatal(int sig, siginfo_t *si, void *uc)
{
    int i = 0;
    while (i < 4 && tb_fatal[i] != sig)
        i++;
    const char *who = tb_who;
    tb_say("toolbox: crashed (");
    tb_say(tb_fatal_name[i]);
    if (who != NULL) {
        tb_say(") in ");
        tb_say(who);
        tb_say(": an FMU that may crash runs safely in a process of its own (--isolate, "
               "isolate = true)\n");
    } else {
        tb_say(") in the toolbox's own process\n");
    }
    sigaction(sig, &tb_prev_fatal[i], NULL);  /* then faulthandler's traceback, or the default */
    tb_pass_on(sig, &tb_prev_fatal[i], si, uc);
}

void tb_arm_crash(void) { tb_front(tb_fatal, tb_prev_fatal, 5, tb_on_fatal); }

/* get and set of any value type: the buffer is passed as it is */
typedef int (*tb_set2)(void *, const unsigned int *, size_t, const void *);
typedef int (*tb_get2)(void *, const unsigned int *, size_t, void *);
typedef int (*tb_set3)(void *, const unsigned int *, size_t, const void *, size_t);
typedef int (*tb_get3)(void *, const unsigned int *, size_t, void *, size_t);
typedef int (*tb_step2)(void *, double, double, int);
typedef int (*tb_step3)(void *, double, double, bool, bool *, bool *, bool *, double *);
/* a function CasADi generated: (arg, res, iw, w, mem) */
typedef int (*tb_casadi)(const double **, double **, long long *, double *, int);
/* model exchange: get or set states or derivatives, set the time */
typedef int (*tb_vec)(void *, double *, size_t);
typedef int (*tb_time)(void *, double);
typedef int (*tb_completed2)(void *, int, int *, int *);
typedef int (*tb_completed3)(void *, bool, bool *, bool *);

enum { TB_SET = 0, TB_GET = 1, TB_STEP = 2, TB_LOAD = 3, TB_TIME = 4, TB_CALL = 5,
       TB_STORE = 6, TB_COPY = 7, TB_INTEGRATE = 8, TB_LOOP = 9, TB_ITER = 10 };

/* how an algebraic loop stopped (the status of its TB_ITER) */
enum { TB_NOT_CONVERGED = 10, TB_SINGULAR = 11, TB_NOT_FINITE = 12 };

/* what TB_INTEGRATE stopped on: a failed call (info[0]), or an event */
enum { TB_EVENT = 100, TB_SET_STATES = 2, TB_SET_TIME = 3, TB_COMPLETED = 4,
       TB_GET_STATES = 5, TB_GET_DERIVATIVES = 6, TB_GET_INDICATORS = 7,
       TB_BAD_INDICATOR = 8 /* an event indicator that is NaN or infinite (status 3) */ };

/* the value types of an FMI buffer; the slots hold every value as a double
 * (integers up to 2^53 exactly, booleans as 0 and 1) */
enum { TB_F64 = 0, TB_F32, TB_I8, TB_U8, TB_I16, TB_U16, TB_I32, TB_U32, TB_I64, TB_BOOL };

static double tb_load(const void *b, int vt, size_t m)
{
    switch (vt) {
    case TB_F32: return ((const float *)b)[m];
    case TB_I8: return ((const int8_t *)b)[m];
    case TB_U8: return ((const uint8_t *)b)[m];
    case TB_I16: return ((const int16_t *)b)[m];
    case TB_U16: return ((const uint16_t *)b)[m];
    case TB_I32: return ((const int32_t *)b)[m];
    case TB_U32: return ((const uint32_t *)b)[m];
    case TB_I64: return (double)((const int64_t *)b)[m];
    case TB_BOOL: return ((const bool *)b)[m] ? 1.0 : 0.0;
    default: return ((const double *)b)[m];
    }
}

static void tb_put(void *b, int vt, size_t m, double v)
{
    switch (vt) {
    case TB_F32: ((float *)b)[m] = (float)v; break;
    case TB_I8: ((int8_t *)b)[m] = (int8_t)v; break;
    case TB_U8: ((uint8_t *)b)[m] = (uint8_t)v; break;
    case TB_I16: ((int16_t *)b)[m] = (int16_t)v; break;
    case TB_U16: ((uint16_t *)b)[m] = (uint16_t)v; break;
    case TB_I32: ((int32_t *)b)[m] = (int32_t)v; break;
    case TB_U32: ((uint32_t *)b)[m] = (uint32_t)v; break;
    case TB_I64: ((int64_t *)b)[m] = (int64_t)v; break;
    case TB_BOOL: ((bool *)b)[m] = v != 0.0; break;
    default: ((double *)b)[m] = v;
    }
}

/* where a recorded value goes: a double, an int64 or a bool column */
enum { TB_REC_F64 = 0, TB_REC_I64 = 1, TB_REC_BOOL = 2 };

typedef struct {
    int kind;                  /* TB_SET, TB_GET, TB_STEP */
    int advance;               /* 0: evaluation, 1: advance */
    int version;               /* FMI 2 or 3 */
    int ratio;                 /* runs when k % ratio == 0 */
    void *fn;                  /* the FMI function */
    void *c;                   /* the component (FMI 2) or instance (FMI 3) */
    const unsigned int *vr;    /* value references */
    size_t n;                  /* values */
    double *buf;               /* the group's values (the block's own buffer) */
    const int *slots;          /* the signal slot of each value */
    bool *flag[3];             /* FMI 3 doStep: eventHandlingNeeded, terminate, earlyReturn */
    double *last;              /* FMI 3 doStep: lastSuccessfulTime */
    const double **arg;        /* TB_CALL: CasADi's arguments, results and work */
    double **res;
    long long *iw;
    double *w;
    double *dst;               /* TB_COPY: n values from buf to dst */
    size_t nvr;                /* FMI: value references (FMI 3 arrays: fewer than n values) */
    int vtype;                 /* TB_SET, TB_GET: the buffer's value type */
    /* TB_INTEGRATE: get states, get derivatives, set states, set time, get
     * event indicators, completedIntegratorStep (or NULL: not needed) */
    void *me[6];
    int solver;                /* TB_INTEGRATE: 0 forward Euler, 1 RK4 */
    int substeps;              /* TB_INTEGRATE: solver steps per communication step */
    int *info;                 /* TB_INTEGRATE out: the failed call, the substep, the event's
                                * kind (1 time or state event, 2 step event, 4 terminate) */
    double *z, *zp;            /* TB_INTEGRATE: the event indicators, now and before */
    size_t nz;
    const double *next_event;  /* TB_INTEGRATE: the next time event (NaN: none) */
    const char *who;           /* the FMU and its block (the crash line), or NULL */
} tb_op;

/* Python's math.isclose(a, b) with its default tolerance (relative 1e-9) */
static int tb_isclose(double a, double b)
{
    if (a == b)
        return 1;
    if (isinf(a) || isinf(b))
        return 0;
    const double d = fabs(a - b);
    return d <= fabs(1e-9 * b) || d <= fabs(1e-9 * a);
}

/* A failed call of TB_INTEGRATE: which, and the solver's time */
static int tb_failed(const tb_op *op, int call, double at, int s)
{
    op->info[0] = call;
    *op->last = at;
    return s;
}

/* One advance of a model-exchange FMU from t to t_end: buf holds the
 * states (the block's own array), dst the derivatives, w the solver's work
 * (x0, k1, k2, k3). Statuses are checked where FmuBlock checks them. */
static int tb_integrate(const tb_op *op, double t, double t_end)
{
    const tb_vec get_x = (tb_vec)op->me[0], get_dx = (tb_vec)op->me[1],
                 set_x = (tb_vec)op->me[2], get_z = (tb_vec)op->me[4];
    const tb_time set_time = (tb_time)op->me[3];
    const size_t nx = op->n, nz = op->nz;
    double *x = op->buf, *dx = op->dst, *x0 = op->w, *k1 = x0 + nx, *k2 = k1 + nx,
           *k3 = k2 + nx, *z = op->z, *zp = op->zp;
    const size_t bytes = nx * sizeof(double);
    const double hs = (t_end - t) / op->substeps;
    const double ne = *op->next_event;
    double tc = t;
    int s;
    for (int i = 1; i <= op->substeps; i++) {
        const double target = i == op->substeps ? t_end : t + i * hs;
        while (tc < target && !tb_isclose(tc, target)) {
            /* the step ends at the next time event before the target */
            const int has = !isnan(ne);
            const double tn = has && target > ne && !tb_isclose(target, ne) ? ne : target;
            const int time_event = has && tb_isclose(tn, ne);
            const double dt = tn - tc;
            if (nx) {
                if ((s = get_x(op->c, x, nx)) > 1)
                    return tb_failed(op, TB_GET_STATES, tc, s);
                if ((s = get_dx(op->c, dx, nx)) > 1)
                    return tb_failed(op, TB_GET_DERIVATIVES, tc, s);
                if (op->solver == 0) {
                    for (size_t m = 0; m < nx; m++)
                        x[m] += dt * dx[m];
                } else {
                    const double half = dt / 2;
                    double *stage[3] = {k1, k2, k3};
                    memcpy(x0, x, bytes);
                    memcpy(k1, dx, bytes);
                    for (int q = 0; q < 3; q++) {        /* k2, k3, k4 (left in dx) */
                        const double at = q < 2 ? tc + half : tn, by = q < 2 ? half : dt;
                        if ((s = set_time(op->c, at)) > 1)
                            return tb_failed(op, TB_SET_TIME, at, s);
                        for (size_t m = 0; m < nx; m++)
                            x[m] = x0[m] + by * stage[q][m];
                        if ((s = set_x(op->c, x, nx)) > 1)
                            return tb_failed(op, TB_SET_STATES, at, s);
                        if ((s = get_dx(op->c, dx, nx)) > 1)
                            return tb_failed(op, TB_GET_DERIVATIVES, at, s);
                        if (q < 2)
                            memcpy(stage[q + 1], dx, bytes);
                    }
                    for (size_t m = 0; m < nx; m++)
                        x[m] = x0[m] + dt / 6 * (k1[m] + 2 * k2[m] + 2 * k3[m] + dx[m]);
                }
                if ((s = set_x(op->c, x, nx)) > 1)
                    return tb_failed(op, TB_SET_STATES, tn, s);
            }
            int state_event = 0;
            if (nz) {
                memcpy(zp, z, nz * sizeof(double));
                if ((s = get_z(op->c, z, nz)) > 1)
                    return tb_failed(op, TB_GET_INDICATORS, tn, s);
                for (size_t m = 0; m < nz; m++) {
                    if (!isfinite(z[m]))
                        return tb_failed(op, TB_BAD_INDICATOR, tn, 3);
                    if ((zp[m] < 0 && z[m] >= 0) || (zp[m] > 0 && z[m] <= 0))
                        state_event = 1;
                }
            }
            if ((s = set_time(op->c, tn)) > 1)
                return tb_failed(op, TB_SET_TIME, tn, s);
            tc = tn;
            int step_event = 0, terminate = 0;
            if (op->me[5] != NULL) {
                if (op->version == 2) {
                    int e = 0, f = 0;
                    s = ((tb_completed2)op->me[5])(op->c, 1, &e, &f);
                    step_event = e != 0;
                    terminate = f != 0;
                } else {
                    bool e = false, f = false;
                    s = ((tb_completed3)op->me[5])(op->c, true, &e, &f);
                    step_event = e;
                    terminate = f;
                }
                if (s > 1)
                    return tb_failed(op, TB_COMPLETED, tn, s);
            }
            if (time_event || state_event || step_event || terminate) {
                op->info[1] = i;
                op->info[2] = (time_event || state_event) | step_event << 1 | terminate << 2;
                *op->last = tc;
                return TB_EVENT;
            }
        }
    }
    return 0;
}

/* ------------------------------------------------------- algebraic loops
 * The work area of a loop of n tear values (op->w): x, g, r, xp, the
 * Jacobian J (n x n, by rows), A and b for the elimination, the difference
 * steps d. op->iw: the iteration, the column being differenced (-1: none),
 * the iterations over the run and the most in one step. op->dst: the
 * tolerance and the relaxation; op->substeps: the iterations allowed;
 * op->solver: 0 Newton, 1 fixed point; op->nvr: TB_ITER's TB_LOOP. */
#pragma GCC push_options
#pragma GCC optimize("fp-contract=off")
static void tb_guess(const tb_op *op, double *S, const double *v)
{
    for (size_t i = 0; i < op->n; i++)
        S[op->slots[i]] = v[i];
}

/* x = x - solve(A, r) by Gaussian elimination with partial pivoting, in
 * the order of toolbox.core.algebraic._solve; 0 when A is singular */
static int tb_newton_update(size_t n, double *A, double *b, double *x)
{
    for (size_t c = 0; c < n; c++) {
        size_t p = c;
        for (size_t i = c + 1; i < n; i++)
            if (fabs(A[i * n + c]) > fabs(A[p * n + c]))
                p = i;
        if (A[p * n + c] == 0.0 || !isfinite(A[p * n + c]))
            return 0;
        if (p != c) {
            for (size_t j = 0; j < n; j++) {
                const double tmp = A[c * n + j];
                A[c * n + j] = A[p * n + j];
                A[p * n + j] = tmp;
            }
            const double tmp = b[c];
            b[c] = b[p];
            b[p] = tmp;
        }
        for (size_t i = c + 1; i < n; i++) {
            const double f = A[i * n + c] / A[c * n + c];
            for (size_t j = c; j < n; j++)
                A[i * n + j] = A[i * n + j] - f * A[c * n + j];
            b[i] = b[i] - f * b[c];
        }
    }
    for (size_t ii = n; ii-- > 0;) {          /* b becomes the solution */
        double sum = b[ii];
        for (size_t j = ii + 1; j < n; j++)
            sum = sum - A[ii * n + j] * b[j];
        b[ii] = sum / A[ii * n + ii];
    }
    for (size_t i = 0; i < n; i++)
        x[i] = x[i] - b[i];
    return 1;
}

static void tb_loop_begin(const tb_op *op, const double *S)
{
    double *x = op->w;
    for (size_t i = 0; i < op->n; i++)
        x[i] = S[op->slots[i]];
    op->iw[0] = 1;
    op->iw[1] = -1;
}

static void tb_loop_done(const tb_op *op, long long it)
{
    op->iw[2] += it;
    if (it > op->iw[3])
        op->iw[3] = it;
}

/* After a pass: 0 converged (go on), 1 jump back for another pass, or a
 * TB_NOT_... status */
static int tb_loop_iter(const tb_op *op, double *S)
{
    const size_t n = op->n;
    double *x = op->w, *g = x + n, *r = g + n, *xp = r + n, *J = xp + n, *A = J + n * n,
           *b = A + n * n, *d = b + n;
    const double tol = op->dst[0], relax = op->dst[1];
    long long *it = &op->iw[0], *col = &op->iw[1];
    if (*col >= 0) {                            /* a column of the Jacobian */
        const size_t j = (size_t)*col;
        for (size_t i = 0; i < n; i++)
            J[i * n + j] = (S[op->slots[i]] - g[i]) / d[j];
        if (j + 1 < n) {
            *col = (long long)(j + 1);
            memcpy(xp, x, n * sizeof(double));
            d[j + 1] = sqrt(2.220446049250313e-16) * fmax(1.0, fabs(x[j + 1]));
            xp[j + 1] = xp[j + 1] + d[j + 1];
            tb_guess(op, S, xp);
            return 1;
        }
        *col = -1;
        for (size_t i = 0; i < n; i++) {
            for (size_t k = 0; k < n; k++)
                A[i * n + k] = J[i * n + k] - (i == k ? 1.0 : 0.0);
            b[i] = r[i];
        }
        if (!tb_newton_update(n, A, b, x))
            return TB_SINGULAR;
        *it += 1;
        if (*it > op->substeps)
            return TB_NOT_CONVERGED;
        tb_guess(op, S, x);
        return 1;
    }
    int converged = 1;
    for (size_t i = 0; i < n; i++) {
        g[i] = S[op->slots[i]];
        r[i] = g[i] - x[i];
        if (!isfinite(r[i]))
            return TB_NOT_FINITE;
    }
    for (size_t i = 0; i < n; i++)
        if (!(fabs(r[i]) <= tol * (1.0 + fabs(g[i]))))
            converged = 0;
    if (converged) {
        tb_loop_done(op, *it);
        return 0;
    }
    if (op->solver == 1) {                      /* fixed point */
        for (size_t i = 0; i < n; i++)
            x[i] = x[i] + relax * r[i];
        *it += 1;
        if (*it > op->substeps)
            return TB_NOT_CONVERGED;
        tb_guess(op, S, x);
        return 1;
    }
    *col = 0;                                   /* Newton: the first column */
    memcpy(xp, x, n * sizeof(double));
    d[0] = sqrt(2.220446049250313e-16) * fmax(1.0, fabs(x[0]));
    xp[0] = xp[0] + d[0];
    tb_guess(op, S, xp);
    return 1;
}
#pragma GCC pop_options

/* Returns -1 when every row ran, else the index of the operation that
 * stopped it (its status in *status). *k_out is the step reached (the step
 * of the stopping operation), *rows_out the rows written. Recorded value q
 * goes to rec[q][(j0 + row) * stride[q]] from S[rec_slots[q]]. */
int tb_run(const tb_op *ops, int nops, double *S, double *P, int nslots, double t0, double h,
           long k, long n_steps, int rows, int jacobi, void **rec, const int *rec_slots,
           const long *stride, const int *rec_type, int nrec, long j0, long *k_out,
           int *rows_out, int *status)
{
    int r = 0;
    *status = 0;
    while (r < rows) {
        if (tb_stop) {                 /* a signal came: Python's handler runs on return */
            tb_stop = 0;
            break;
        }
        const double t = t0 + (double)k * h;
        const double *src = S;
        if (jacobi && k > 0) {
            memcpy(P, S, (size_t)nslots * sizeof(double));
            src = P;
        }
        for (int pass = 0; pass < 2; pass++) {
            if (pass == 1) {                       /* the row, after the evaluations */
                for (int q = 0; q < nrec; q++) {
                    const long at = (j0 + r) * stride[q];
                    const double v = S[rec_slots[q]];
                    if (rec_type[q] == TB_REC_F64)
                        ((double *)rec[q])[at] = v;
                    else if (rec_type[q] == TB_REC_I64)
                        ((int64_t *)rec[q])[at] = (int64_t)v;
                    else
                        ((bool *)rec[q])[at] = v != 0.0;
                }
                r++;
                if (k == n_steps)
                    goto done;
            }
            for (int o = 0; o < nops; o++) {
                const tb_op *op = &ops[o];
                if (op->advance != pass || k % op->ratio)
                    continue;
                int s = 0;
                if (op->who != NULL)
                    tb_who = op->who;
                if (op->kind == TB_LOAD) {
                    for (size_t m = 0; m < op->n; m++)
                        op->buf[m] = src[op->slots[m]];
                    continue;
                } else if (op->kind == TB_LOOP) {
                    tb_loop_begin(op, S);
                    continue;
                } else if (op->kind == TB_ITER) {
                    const tb_op *begin = &ops[op->nvr];
                    s = tb_loop_iter(begin, S);
                    if (s == 1) {
                        o = (int)op->nvr;       /* the loop's first member next */
                        continue;
                    }
                    if (s != 0)
                        goto stop;
                    continue;
                } else if (op->kind == TB_TIME) {
                    op->buf[0] = t;
                    continue;
                } else if (op->kind == TB_CALL) {
                    s = ((tb_casadi)op->fn)(op->arg, op->res, op->iw, op->w, 0);
                    if (s != 0) {
                        s = 3;            /* CasADi's generated code fails only on memory */
                        goto stop;
                    }
                    continue;
                } else if (op->kind == TB_STORE) {
                    for (size_t m = 0; m < op->n; m++)
                        S[op->slots[m]] = op->buf[m];
                    continue;
                } else if (op->kind == TB_COPY) {
                    memcpy(op->dst, op->buf, op->n * sizeof(double));
                    continue;
                } else if (op->kind == TB_SET) {
                    if (op->vtype == TB_F64)
                        for (size_t m = 0; m < op->n; m++)
                            op->buf[m] = src[op->slots[m]];
                    else
                        for (size_t m = 0; m < op->n; m++)
                            tb_put(op->buf, op->vtype, m, src[op->slots[m]]);
                    s = op->version == 2 ? ((tb_set2)op->fn)(op->c, op->vr, op->nvr, op->buf)
                                         : ((tb_set3)op->fn)(op->c, op->vr, op->nvr, op->buf,
                                                             op->n);
                    if (s > 1)
                        goto stop;
                } else if (op->kind == TB_INTEGRATE) {
                    s = tb_integrate(op, t, t + (double)op->ratio * h);
                    if (s > 1)
                        goto stop;
                } else if (op->kind == TB_GET) {
                    s = op->version == 2 ? ((tb_get2)op->fn)(op->c, op->vr, op->nvr, op->buf)
                                         : ((tb_get3)op->fn)(op->c, op->vr, op->nvr, op->buf,
                                                             op->n);
                    if (s > 1)
                        goto stop;
                    if (op->vtype == TB_F64)
                        for (size_t m = 0; m < op->n; m++)
                            S[op->slots[m]] = op->buf[m];
                    else
                        for (size_t m = 0; m < op->n; m++)
                            S[op->slots[m]] = tb_load(op->buf, op->vtype, m);
                } else {
                    const double dt = (double)op->ratio * h;
                    if (op->version == 2) {
                        s = ((tb_step2)op->fn)(op->c, t, dt, 1);
                        if (s > 1)
                            goto stop;
                    } else {
                        s = ((tb_step3)op->fn)(op->c, t, dt, true, op->flag[0], op->flag[1],
                                                op->flag[2], op->last);
                        if (s > 1 || *op->flag[1] || *op->flag[2])
                            goto stop;
                    }
                }
                continue;
            stop:
                tb_who = NULL;
                *status = s;
                *k_out = k;
                *rows_out = r;
                return o;
            }
        }
        k++;
    }
done:
    tb_who = NULL;
    *k_out = k;
    *rows_out = r;
    return -1;
}
