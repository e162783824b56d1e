/* The compiled stepping kernel of kneecosim's co-simulation master.
 *
 * The same loop as orchestration/master/algorithm.py and System._advance, over the same step plan, for
 * systems whose FMUs are all native FMI 2.0 / 3.0 co-simulation binaries: the Python master
 * loads, wires, starts and initialises the FMUs, then hands this loop the FMUs' own function
 * pointers, instance handles, value-reference tables and the addresses of the master's value
 * buffers (the same memory the Python loop reads and writes), and steps one segment of the base
 * grid per call. It stops, leaving every buffer as the Python loop would have left it, at
 *   - the segment's end (an event, a progress report or a Ctrl-C check is due: Python's job);
 *   - the first grid point at or after next_change (a manipulator is due);
 *   - the first FMI call returning more than Warning, or the first non-finite Real output:
 *     it records which instance, which call and what status; the Python side turns that into
 *     the exception the Python loop would have raised (same message, same outcome);
 *   - an FMI 3.0 doStep asking to terminate the simulation.
 * Recorded rows (time, then each recorded value) are written into the caller's buffer.
 * It knows FMI, nothing about what the FMUs model. Compiled with -ffp-contract=off: every grid
 * time is computed as Python computes it (start + k * base, t + h), bit for bit.
 */
#define _POSIX_C_SOURCE 200112L /* clock_gettime, clock_nanosleep under -std=c99 */
#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <time.h>

typedef int (*set_real_fn)(void *, const uint32_t *, size_t, const double *);
typedef int (*get_real_fn)(void *, const uint32_t *, size_t, double *);
typedef int (*do_step2_fn)(void *, double, double, int);
typedef int (*set_f64_fn)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*get_f64_fn)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*do_step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);

/* Calls named in kc_plan.fail_call. */
enum { KC_SET = 1, KC_DO_STEP = 2, KC_GET = 3, KC_NON_FINITE = 4, KC_TERMINATE = 5 };
/* Return values of kc_run. */
enum { KC_DONE = 0, KC_FAULT = 1 };

typedef struct {
    void *handle;   /* fmi2Component / fmi3Instance */
    void *set_real; /* fmi2SetReal or fmi3SetFloat64 */
    void *get_real; /* fmi2GetReal or fmi3GetFloat64 */
    void *do_step;  /* fmi2DoStep or fmi3DoStep */
    int64_t fmi3;
    int64_t multiple; /* steps every multiple-th grid point */
    double h;         /* multiple * base, as Python computed it */
    double index;     /* the crash guard's code of this instance */
    int64_t n_in;
    const uint32_t *in_vrs;
    double *in_values;
    double *const *in_sources; /* where each input's value lives (a source's output buffer) */
    int64_t n_out;
    const uint32_t *out_vrs;
    double *out_values;
    double spent; /* wall seconds inside doStep, accumulated */
    int64_t overruns; /* paced: doSteps longer than multiple * period_ns (accumulated) */
} kc_component;

typedef struct {
    int64_t n_comp;
    kc_component *comps; /* in stepping order */
    int64_t jacobi;
    double start, base;
    int64_t every; /* a row after every every-th base step */
    int64_t n_rec;
    double *const *rec; /* recorded values */
    double *rows;       /* row buffer, (1 + n_rec) doubles a row */
    int64_t row_capacity;
    int64_t n_rows; /* rows written by the last call */
    double *where;  /* the crash guard's cell: (time, instance code) */
    double in_master;
    int64_t timed; /* measure the wall time of each doStep */
    int64_t k;     /* grid point: the next step to take (in and out) */
    int64_t fail_comp, fail_call, fail_status;
    /* Pacing (orchestration/master/pacing.py): period_ns 0 = not paced. Step k is released at
     * t0_ns + (k - k0) * period_ns on CLOCK_MONOTONIC; its deadline is the next release. */
    int64_t period_ns, t0_ns, k0;
    double *late_us;  /* the lateness of each step this call took, us (capacity: the segment) */
    int64_t n_late;   /* written by the last call */
    int64_t misses;   /* steps that ended after their deadline (accumulated) */
} kc_plan;

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + (int64_t)ts.tv_nsec;
}

/* Before step k: count the previous step's deadline miss, sleep until step k's release (an
 * absolute time: no drift), record how late step k begins. */
static void pace(kc_plan *p, int64_t k) {
    int64_t release = p->t0_ns + (k - p->k0) * p->period_ns;
    if (k > p->k0 && now_ns() > release) p->misses += 1;
    struct timespec ts = {(time_t)(release / 1000000000), (long)(release % 1000000000)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
    }
    p->late_us[p->n_late++] = 1e-3 * (double)(now_ns() - release);
}

static int fault(kc_plan *p, int64_t comp, int64_t call, int64_t status) {
    p->fail_comp = comp;
    p->fail_call = call;
    p->fail_status = status;
    p->where[1] = p->comps[comp].index;
    return KC_FAULT;
}

static int set_inputs(kc_component *c) {
    for (int64_t i = 0; i < c->n_in; ++i) c->in_values[i] = *c->in_sources[i];
    if (c->fmi3)
        return ((set_f64_fn)c->set_real)(c->handle, c->in_vrs, (size_t)c->n_in, c->in_values,
                                         (size_t)c->n_in);
    return ((set_real_fn)c->set_real)(c->handle, c->in_vrs, (size_t)c->n_in, c->in_values);
}

static int get_outputs(kc_component *c) {
    if (c->fmi3)
        return ((get_f64_fn)c->get_real)(c->handle, c->out_vrs, (size_t)c->n_out,
                                         c->out_values, (size_t)c->n_out);
    return ((get_real_fn)c->get_real)(c->handle, c->out_vrs, (size_t)c->n_out, c->out_values);
}

static int finite_outputs(const kc_component *c) {
    for (int64_t i = 0; i < c->n_out; ++i)
        if (!isfinite(c->out_values[i])) return 0;
    return 1;
}

/* One doStep of c from t; KC_TERMINATE when an FMI 3.0 instance asks to end the run. */
static int do_step(kc_plan *p, kc_component *c, double t, int *status) {
    double w0 = p->timed ? now() : 0.0;
    bool terminate = false;
    if (c->fmi3) {
        bool event = false, early = false;
        double last = t;
        *status = ((do_step3_fn)c->do_step)(c->handle, t, c->h, true, &event, &terminate, &early,
                                            &last);
    } else {
        *status = ((do_step2_fn)c->do_step)(c->handle, t, c->h, 1);
    }
    if (p->timed) {
        double dw = now() - w0;
        c->spent += dw;
        if (p->period_ns && dw * 1e9 > (double)(c->multiple * p->period_ns)) c->overruns += 1;
    }
    return terminate && *status <= 1; /* a failed step is a failure, whatever it asks */
}

/* Gauss-Seidel: in stepping order each due component sets its inputs, steps and gets its
 * outputs (algorithm.step_closure with exchange). */
static int step_gauss_seidel(kc_plan *p, int64_t k, double t) {
    for (int64_t i = 0; i < p->n_comp; ++i) {
        kc_component *c = &p->comps[i];
        if (k % c->multiple) continue;
        int status;
        p->where[0] = t;
        p->where[1] = c->index;
        if (c->n_in && (status = set_inputs(c)) > 1) return fault(p, i, KC_SET, status);
        int terminate = do_step(p, c, t, &status);
        if (status > 1) return fault(p, i, KC_DO_STEP, status);
        if (terminate) return fault(p, i, KC_TERMINATE, status);
        if (c->n_out) {
            if ((status = get_outputs(c)) > 1) return fault(p, i, KC_GET, status);
            if (!finite_outputs(c)) return fault(p, i, KC_NON_FINITE, 0);
        }
        p->where[1] = p->in_master;
    }
    return KC_DONE;
}

/* Jacobi: every due component sets its inputs from the previous grid point, then each steps,
 * then the components whose own step ends at k + 1 get their outputs (algorithm.Jacobi). */
static int step_jacobi(kc_plan *p, int64_t k, double t) {
    int status;
    p->where[0] = t;
    for (int64_t i = 0; i < p->n_comp; ++i) {
        kc_component *c = &p->comps[i];
        if (k % c->multiple) continue;
        p->where[1] = c->index;
        if (c->n_in && (status = set_inputs(c)) > 1) return fault(p, i, KC_SET, status);
    }
    for (int64_t i = 0; i < p->n_comp; ++i) {
        kc_component *c = &p->comps[i];
        if (k % c->multiple) continue;
        p->where[0] = t;
        p->where[1] = c->index;
        int terminate = do_step(p, c, t, &status);
        if (status > 1) return fault(p, i, KC_DO_STEP, status);
        if (terminate) return fault(p, i, KC_TERMINATE, status);
        p->where[1] = p->in_master;
    }
    for (int64_t i = 0; i < p->n_comp; ++i) {
        kc_component *c = &p->comps[i];
        if ((k + 1) % c->multiple) continue;
        p->where[1] = c->index;
        if (c->n_out) {
            if ((status = get_outputs(c)) > 1) return fault(p, i, KC_GET, status);
            if (!finite_outputs(c)) return fault(p, i, KC_NON_FINITE, 0);
        }
    }
    p->where[1] = p->in_master;
    return KC_DONE;
}

static void record(kc_plan *p, double t) {
    double *row = p->rows + p->n_rows * (1 + p->n_rec);
    row[0] = t;
    for (int64_t j = 0; j < p->n_rec; ++j) row[1 + j] = *p->rec[j];
    p->n_rows += 1;
}

/* Step from grid point p->k up to (not including) k_end, or to the first later grid point at
 * or after next_change; the first step is always taken (the caller applied what was due).
 * Rows go to p->rows from its start (the caller sized it for the segment). */
int kc_run(kc_plan *p, int64_t k_end, double next_change) {
    int64_t k = p->k;
    int64_t first = k;
    p->n_rows = 0;
    p->n_late = 0;
    while (k < k_end) {
        double t = p->start + (double)k * p->base;
        if (k != first && t >= next_change) break;
        if (!((k + 1) % p->every) && p->n_rows >= p->row_capacity) break; /* buffer full */
        if (p->period_ns) pace(p, k);
        int rc = p->jacobi ? step_jacobi(p, k, t) : step_gauss_seidel(p, k, t);
        if (rc != KC_DONE) {
            p->k = k;
            return rc;
        }
        k += 1;
        if (!(k % p->every)) record(p, p->start + (double)k * p->base);
    }
    p->k = k;
    return KC_DONE;
}

/* The layout the Python side checks before it trusts the structures. */
int64_t kc_sizes(int64_t which) {
    return which == 0 ? (int64_t)sizeof(kc_component) : (int64_t)sizeof(kc_plan);
}
