/* The compiled step kernel of cosim's master (cosim/step_kernel.py builds its program; cosim/master.py
 * is the readable reference it must reproduce bit for bit).
 *
 * A macro step is a program of operations compiled once per execution: gathers of inputs from the
 * signal array, FMI set/doStep/get calls made straight through the FMUs' function pointers, puts of
 * outputs, the input extrapolation, the recorded row. The kernel runs the program for the macro steps
 * k_begin..k_end; it returns to Python for what Python keeps — a Python block's call (PYTHON, the op
 * named in state->op), a full record chunk, a failed call, a non-finite output, an FMU's end — and
 * resumes where it stopped. Floating point follows the Python path exactly: no contraction into fused
 * multiply-adds (-ffp-contract=off), the same products and sums in the same order. C99. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

enum {
    OP_GUARD = 1,         /* skip the next `skip` ops unless the condition `flavor` holds for k and m */
    OP_HISTORY,           /* y_k into the history row k % 3 */
    OP_EXTRAPOLATE,       /* the mean of the extrapolation over a step of m H into `extrapolated` */
    OP_GATHER,            /* b[j] = a[index[j]] (a: `flavor` SOURCE_OUTPUTS, SOURCE_STALE or a pointer) */
    OP_PUT,               /* outputs[index[j]] = a[j] */
    OP_MARK,              /* the call marker: which component makes which call (a crash names it) */
    OP_SET,               /* an FMI set call (values converted from the view a[] when not in place) */
    OP_GET,               /* an FMI get call (values converted into the view a[] when not in place) */
    OP_STEP2,             /* fmi2DoStep(t, m H) */
    OP_STEP3,             /* fmi3DoStep(t, m H), its terminate flag read */
    OP_ROW,               /* the staging row into the record chunk */
    OP_FINITE,            /* every signal finite */
    OP_PYTHON,            /* a Python call: back to Python */
    OP_LOOP,              /* an algebraic loop of one torn signal, solved here: of the `skip` ops after it,
                             all but the last are one pass through its members (cosim/loops.py,
                             LoopSolver._solve_scalar_loop), the last the Python call that solves it instead */
    OP_FINITE_BUFFER      /* in a loop pass: a member's outputs a[0..n) finite, else the pass is abandoned */
};

enum { WHEN_EVERY = 1, WHEN_MID_READ, WHEN_END_OF_STEP, WHEN_RECORD };  /* OP_GUARD conditions */
enum { SOURCE_POINTER = 0, SOURCE_OUTPUTS, SOURCE_STALE };               /* OP_GATHER sources */
enum {                                                                  /* element types of OP_SET/OP_GET */
    AS_IN_PLACE = 0, AS_FLOAT64, AS_FLOAT32, AS_INT8, AS_UINT8, AS_INT16, AS_UINT16, AS_INT32, AS_UINT32,
    AS_INT64, AS_UINT64, AS_BOOL
};
enum { DONE = 0, PYTHON = 1, CHUNK_FULL = 2, FAILED = 3, NON_FINITE = 4, TERMINATED = 5 };

typedef int (*Fmi2Transfer)(void *, const unsigned int *, size_t, void *);
typedef int (*Fmi3Transfer)(void *, const unsigned int *, size_t, void *, size_t);
typedef int (*Fmi2DoStep)(void *, double, double, int);
typedef int (*Fmi3DoStep)(void *, double, double, _Bool, _Bool *, _Bool *, _Bool *, double *);

typedef struct {
    int32_t code, flavor;   /* op kind; its variant (condition, source, element type, FMI version) */
    int32_t m, skip;        /* a component's step multiple; ops a guard skips */
    int64_t n;              /* elements of a, b, index (a set/get: of the view a) */
    int64_t mark;           /* the call code OP_MARK writes */
    void *function, *instance;
    const unsigned int *vrs;
    int64_t n_vr, n_values; /* value references; values of the FMI call (arrays: every element) */
    void *values;           /* the FMI call's typed values */
    double *a, *b;
    const intptr_t *index;  /* a set/get: where each view element sits in values; NULL: in order */
    _Bool *flags;           /* OP_STEP3: eventHandlingNeeded, terminateSimulation, earlyReturn */
    double *last_time;      /* OP_STEP3: lastSuccessfulTime */
    double weights[3][3];   /* OP_EXTRAPOLATE: (w_k, w_k-1, w_k-2) by order 1 and 2 (row 0 unused) */
} Op;

typedef struct {
    int64_t k, k_end, op;   /* the macro step, the one after the last to run, the op to resume at */
    int64_t order, last_m;  /* this step's extrapolation order; the step multiple last extrapolated for */
    int64_t extrapolation, decimation, gauss_seidel;
    double t0, H;           /* [s] start time, macro step */
    double *outputs, *extrapolated, *history;  /* signals; history: 3 rows of n_signals */
    int64_t n_signals, n_continuous;
    double *stage_row;      /* [row number, recorded values...] */
    int64_t row_length;
    double *block;          /* the record chunk: capacity rows of row_length */
    int64_t capacity, fill, written;
    int64_t *call_marker, *step_marker;
    int64_t n_ops;
    Op *ops;
    int64_t failed_op, status;  /* FAILED: the op and the FMI status */
    /* the loop solver's constants (cosim/loops.py) and scipy's compiled brentq (NULL: loops are Python's) */
    double loop_rtol, loop_atol, loop_perturbation;
    int64_t loop_max_iterations, brent_max_iterations;
    void *brentq;
} State;

/* scipy.optimize.cython_optimize's brentq: the compiled code scipy.optimize.brentq runs (Zeros/brentq.c) */
typedef double (*Residual)(double, void *);
typedef struct { int funcalls, iterations, error_num; double root; } BrentOutput;
typedef double (*Brentq)(Residual, double, double, void *, double, double, int, BrentOutput *);

static int holds(const State *s, const Op *op) {
    const int64_t k = s->k, m = op->m;
    switch (op->flavor) {
    case WHEN_EVERY: return k % m == 0;
    case WHEN_MID_READ: return k % m != 0 && (k + 1) % m == 0;
    case WHEN_END_OF_STEP: return (k + 1) % m == 0;
    case WHEN_RECORD: return k % s->decimation == 0;
    default: return 0;
    }
}

static void extrapolate(State *s, const Op *op) {
    const int64_t n = s->n_signals, nc = s->n_continuous, k = s->k;
    const double *w = op->weights[s->order];
    const double *y0 = s->history + (k % 3) * n, *y1 = s->history + ((k - 1) % 3) * n;
    const double *y2 = s->history + ((k - 2 + 3) % 3) * n;
    double *e = s->extrapolated;
    int64_t j;
    /* numpy's order: e = y_k w0; e = e + y_k-1 w1; e = e + y_k-2 w2 (each product rounded) */
    for (j = 0; j < n; j++) e[j] = y0[j] * w[0];
    if (w[1] != 0.0)
        for (j = 0; j < n; j++) e[j] = e[j] + y1[j] * w[1];
    if (w[2] != 0.0)
        for (j = 0; j < n; j++) e[j] = e[j] + y2[j] * w[2];
    for (j = nc; j < n; j++) e[j] = y0[j];  /* sampled signals are held, never extrapolated */
}

#define TO_VALUES(T) do { T *v = (T *)op->values; \
        if (op->index) for (j = 0; j < op->n; j++) v[op->index[j]] = (T)op->a[j]; \
        else for (j = 0; j < op->n; j++) v[j] = (T)op->a[j]; } while (0)
#define FROM_VALUES(T) do { const T *v = (const T *)op->values; \
        if (op->index) for (j = 0; j < op->n; j++) op->a[j] = (double)v[op->index[j]]; \
        else for (j = 0; j < op->n; j++) op->a[j] = (double)v[j]; } while (0)

static void to_values(const Op *op) {
    int64_t j;
    switch (op->flavor & 0xff) {
    case AS_FLOAT64: TO_VALUES(double); break;
    case AS_FLOAT32: TO_VALUES(float); break;
    case AS_INT8: TO_VALUES(int8_t); break;
    case AS_UINT8: TO_VALUES(uint8_t); break;
    case AS_INT16: TO_VALUES(int16_t); break;
    case AS_UINT16: TO_VALUES(uint16_t); break;
    case AS_INT32: TO_VALUES(int32_t); break;
    case AS_UINT32: TO_VALUES(uint32_t); break;
    case AS_INT64: TO_VALUES(int64_t); break;
    case AS_UINT64: TO_VALUES(uint64_t); break;
    case AS_BOOL: TO_VALUES(_Bool); break;
    default: break;
    }
}

static void from_values(const Op *op) {
    int64_t j;
    switch (op->flavor & 0xff) {
    case AS_FLOAT64: FROM_VALUES(double); break;
    case AS_FLOAT32: FROM_VALUES(float); break;
    case AS_INT8: FROM_VALUES(int8_t); break;
    case AS_UINT8: FROM_VALUES(uint8_t); break;
    case AS_INT16: FROM_VALUES(int16_t); break;
    case AS_UINT16: FROM_VALUES(uint16_t); break;
    case AS_INT32: FROM_VALUES(int32_t); break;
    case AS_UINT32: FROM_VALUES(uint32_t); break;
    case AS_INT64: FROM_VALUES(int64_t); break;
    case AS_UINT64: FROM_VALUES(uint64_t); break;
    case AS_BOOL: FROM_VALUES(_Bool); break;
    default: break;
    }
}

#define FMI3_CALL 0x100  /* flavor bit of OP_SET and OP_GET: the FMI 3.0 signature (nValues) */

static int transfer(const Op *op) {
    if (op->flavor & FMI3_CALL)
        return ((Fmi3Transfer)op->function)(op->instance, op->vrs, (size_t)op->n_vr, op->values, (size_t)op->n_values);
    return ((Fmi2Transfer)op->function)(op->instance, op->vrs, (size_t)op->n_vr, op->values);
}

/* One pass of a loop's members: the torn value in, the members' feed-through (gathers, sets, gets,
 * puts, their outputs finite), the value the loop gives back for it. `failed` 1: an output not finite
 * or a NaN residual (Python then solves the loop itself, from the same start, and says why); 2: an FMI
 * call failed (the FMU is in its error state now: the call is reported as the main loop reports one). */
typedef struct {
    State *s;
    const Op *loop;
    int failed;
} LoopPass;

static int run_basic(State *s, const Op *op);

static double residual(double value, void *data) {
    LoopPass *pass = (LoopPass *)data;
    State *s = pass->s;
    const Op *loop = pass->loop;
    const intptr_t tear = loop->index[0];
    int64_t i;
    double r;
    if (pass->failed) return 0.0;  /* abandoned: make brentq stop at once (f = 0 ends it) */
    s->outputs[tear] = value;
    for (i = 1; i < loop->skip; i++) {
        const int done = run_basic(s, loop + i);
        if (done <= 0) {
            pass->failed = done < 0 ? 2 : 1;
            return 0.0;
        }
    }
    r = s->outputs[tear] - value;
    if (isnan(r)) {  /* scipy's brentq wrapper refuses a NaN */
        pass->failed = 1;
        return 0.0;
    }
    return r;
}

static double larger(double a, double b) { return b > a ? b : a; }  /* Python's max(a, b) */

/* Newton from the last value until r changes sign, then Brent's method on the bracket: operation for
 * operation LoopSolver._solve_scalar_loop, so that both give the same bits. 1: solved (the members
 * evaluated at the solution); 0: Python is to solve it (no convergence, a non-finite value); -1: an
 * FMI call failed (s->failed_op, s->status). */
static int solve_scalar_loop(State *s, const Op *loop) {
    LoopPass pass = {s, loop, 0};
    const double rtol = s->loop_rtol, atol = s->loop_atol;
    const double start = s->outputs[loop->index[0]];
    double value = start, r, low = 0.0, high = 0.0;
    int64_t iteration;
    int bracketed = 0;
    r = residual(value, &pass);
    for (iteration = 0; iteration < s->loop_max_iterations && !pass.failed; iteration++) {
        const double scale = larger(fabs(value), fabs(value + r));
        double h, r_probe;
        if (fabs(r) <= rtol * scale + atol) return 1;
        h = s->loop_perturbation * larger(scale, atol);
        r_probe = residual(value + h, &pass);
        if ((r_probe > 0) != (r > 0)) {
            low = value;
            high = value + h;
        } else {
            const double slope = (r_probe - r) / h;
            double candidate = slope != 0 ? value - r / slope : value + r;  /* no slope: a substitution */
            double r_candidate = residual(candidate, &pass);
            if ((r_candidate > 0) == (r > 0) && fabs(r_candidate) > 0.5 * fabs(r) && slope != 0) {
                const double substituted = value + r;  /* Newton crawls at a kink: a substitution */
                const double r_substituted = residual(substituted, &pass);
                if ((r_substituted > 0) != (r > 0) || fabs(r_substituted) < fabs(r_candidate)) {
                    candidate = substituted;
                    r_candidate = r_substituted;
                } else {
                    residual(candidate, &pass);
                }
            }
            if ((r_candidate > 0) == (r > 0)) {
                value = candidate;
                r = r_candidate;
                continue;
            }
            low = value <= candidate ? value : candidate;
            high = value <= candidate ? candidate : value;
        }
        bracketed = 1;
        break;
    }
    if (pass.failed == 2) return -1;
    if (pass.failed || !bracketed || s->brentq == NULL) goto python;
    {
        BrentOutput out = {0, 0, 0, 0.0};
        const double root = ((Brentq)s->brentq)(residual, low, high, &pass, atol, rtol,
                                                (int)s->brent_max_iterations, &out);
        if (pass.failed == 2) return -1;
        if (pass.failed || out.error_num != 0) goto python;
        r = residual(root, &pass);
        if (fabs(r) > rtol * larger(fabs(root), fabs(root + r)) + atol) {
            /* a jump inside the bracket: the side with the smaller residual */
            if (fabs(residual(root * (1 + rtol) + atol, &pass)) >= fabs(r)) residual(root, &pass);
        }
        if (pass.failed == 2) return -1;
        if (!pass.failed) return 1;
    }
python:
    s->outputs[loop->index[0]] = start;  /* Python starts where this started */
    return 0;
}

/* The ops a loop pass is made of: 1 done; 0 an output not finite; -1 an FMI call failed (the op and
 * its status in s->failed_op, s->status). */
static int run_basic(State *s, const Op *op) {
    int64_t j;
    int status;
    switch (op->code) {
    case OP_GATHER: {
        const double *from = op->flavor == SOURCE_OUTPUTS ? s->outputs : op->a;
        for (j = 0; j < op->n; j++) op->b[j] = from[op->index[j]];
        return 1;
    }
    case OP_PUT:
        for (j = 0; j < op->n; j++) s->outputs[op->index[j]] = op->a[j];
        return 1;
    case OP_MARK:
        *s->call_marker = op->mark;
        return 1;
    case OP_SET:
        if ((op->flavor & 0xff) != AS_IN_PLACE) to_values(op);
        status = transfer(op);
        break;
    case OP_GET:
        status = transfer(op);
        if (status <= 1 && (op->flavor & 0xff) != AS_IN_PLACE) from_values(op);
        break;
    case OP_FINITE_BUFFER:
        for (j = 0; j < op->n; j++)
            if (!isfinite(op->a[j])) return 0;
        return 1;
    default:
        return 0;
    }
    if (status > 1) {
        s->failed_op = op - s->ops;
        s->status = status;
        return -1;
    }
    return 1;
}

/* Run the program over macro steps s->k .. s->k_end - 1 from op s->op; the return code says why it
 * stopped, s->k and s->op where (PYTHON: the op to run in Python, then resume at s->op + 1). */
int cosim_run_steps(State *s) {
    for (; s->k < s->k_end; s->k++, s->op = 0) {
        const int64_t k = s->k;
        const double t = s->t0 + (double)k * s->H;
        int64_t i;
        if (s->op == 0) {
            *s->step_marker = k;
            s->order = k < s->extrapolation ? k : s->extrapolation;
            s->last_m = 0;
        }
        for (i = s->op; i < s->n_ops; i++) {
            const Op *op = s->ops + i;
            int64_t j;
            int status;
            switch (op->code) {
            case OP_GUARD:
                if (!holds(s, op)) i += op->skip;
                break;
            case OP_HISTORY:
                memcpy(s->history + (k % 3) * s->n_signals, s->outputs, (size_t)s->n_signals * sizeof(double));
                break;
            case OP_EXTRAPOLATE:
                if (s->order && op->m != s->last_m) {
                    extrapolate(s, op);
                    s->last_m = op->m;
                }
                break;
            case OP_GATHER: {
                const double *from = op->flavor == SOURCE_OUTPUTS ? s->outputs
                                   : op->flavor == SOURCE_STALE ? (s->order ? s->extrapolated : s->outputs) : op->a;
                for (j = 0; j < op->n; j++) op->b[j] = from[op->index[j]];
                break;
            }
            case OP_PUT:
                for (j = 0; j < op->n; j++) s->outputs[op->index[j]] = op->a[j];
                break;
            case OP_MARK:
                *s->call_marker = op->mark;
                break;
            case OP_SET:
                if ((op->flavor & 0xff) != AS_IN_PLACE) to_values(op);
                status = transfer(op);
                if (status > 1) goto failed;
                break;
            case OP_GET:
                status = transfer(op);
                if (status > 1) goto failed;
                if ((op->flavor & 0xff) != AS_IN_PLACE) from_values(op);
                break;
            case OP_STEP2:
                status = ((Fmi2DoStep)op->function)(op->instance, t, (double)op->m * s->H, 1);
                if (status > 1) goto failed;
                break;
            case OP_STEP3:
                status = ((Fmi3DoStep)op->function)(op->instance, t, (double)op->m * s->H, 1, op->flags,
                                                    op->flags + 1, op->flags + 2, op->last_time);
                if (status > 1) goto failed;
                if (op->flags[1]) {
                    s->op = i;
                    return TERMINATED;
                }
                break;
            case OP_ROW:
                if (s->written != k / s->decimation) {  /* not the next row: Python's add decides */
                    s->op = i;
                    return PYTHON;
                }
                s->stage_row[0] = (double)(k / s->decimation);
                memcpy(s->block + s->fill * s->row_length, s->stage_row, (size_t)s->row_length * sizeof(double));
                s->fill++;
                s->written++;
                if (s->fill == s->capacity) {
                    s->op = i + 1;
                    return CHUNK_FULL;
                }
                break;
            case OP_FINITE:
                for (j = 0; j < s->n_signals; j++)
                    if (!isfinite(s->outputs[j])) {
                        s->op = i;
                        return NON_FINITE;
                    }
                break;
            case OP_PYTHON:
                s->op = i;
                return PYTHON;
            case OP_LOOP:
                switch (solve_scalar_loop(s, op)) {
                case 0:  /* Python's LoopSolver takes it from the start: the last op of the loop's */
                    s->op = i + op->skip;
                    return PYTHON;
                case -1:
                    s->op = s->failed_op;
                    return FAILED;
                default:
                    i += op->skip;
                }
                break;
            default:
                break;
            }
            continue;
        failed:
            s->op = i;
            s->failed_op = i;
            s->status = status;
            return FAILED;
        }
    }
    return DONE;
}
