/* The master's stepping loop in C, for a chunk of communication steps (cosim/stepping.py, docs/cosim.md).
 *
 * For systems of FMI 2.0 co-simulation FMUs that exchange Real ports only, with rollback off: the same calls in
 * the same order as cosim/master.py's Python loop, on the master's own arrays. Step k of the chunk, from
 * times[k] to times[k + 1] = times[k] + h:
 *
 *     inputs driven by scenario sources <- sources[k, :]      (evaluated by the master at times[k])
 *     Gauss-Seidel: for each FMU in sequence: its inputs <- the outputs they are connected to, fmi2SetReal,
 *                   fmi2DoStep(times[k], h, fmi2True), fmi2GetReal, every Real output checked finite
 *     Jacobi:       every connected input <- its output first, then the FMUs as above without the gather
 *     rows[k, :] <- the recorded columns (a copy of row0, the template, with the tapped outputs and inputs)
 *
 * A status worse than fmi2Warning from any call, or a non-finite output, stops the chunk before that step is
 * recorded: run_steps returns the number of steps completed and fills *stop (which FMU, which call, its status,
 * the index of the non-finite output); the master then raises what its Python loop raises for that status.
 * No allocation; nothing kept between calls.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

typedef long long index_t;
typedef int (*SetReal)(void *component, const unsigned int *vr, size_t n, const double *values);
typedef int (*DoStep)(void *component, double t, double h, int no_set_state_prior);
typedef int (*GetReal)(void *component, const unsigned int *vr, size_t n, double *values);

enum { STOP_NONE = 0, STOP_SET = 1, STOP_STEP = 2, STOP_GET = 3, STOP_NOT_FINITE = 4 };
#define WARNING_STATUS 1

typedef struct {
    void *component;
    SetReal set_real;
    DoStep do_step;
    GetReal get_real;
    const unsigned int *in_vr;
    size_t n_in;
    double *in;                     /* the FMU's slice of the master's input array */
    const unsigned int *out_vr;
    size_t n_out;
    double *out;                    /* the FMU's slice of the master's output array */
    size_t n_checked;               /* its first n_checked outputs are checked finite */
    const index_t *gather_dst, *gather_src;     /* inp[dst] = out[src], the connections into this FMU */
    size_t n_gather;
} Unit;

typedef struct {
    const Unit *units;
    size_t n_units;
    double *out, *inp;              /* the master's float output and input arrays */
    int jacobi;
    const index_t *gather_dst, *gather_src;     /* every connection (Jacobi) */
    size_t n_gather;
    const index_t *source_idx;      /* inputs set from `sources`, in its column order */
    size_t n_sources;
    const index_t *rec_out_col, *rec_out_idx;   /* row[col] = out[idx] */
    size_t n_rec_out;
    const index_t *rec_in_col, *rec_in_idx;     /* row[col] = inp[idx] */
    size_t n_rec_in;
    const double *row0;             /* the row template (inputs nobody drives hold their start values) */
    size_t n_cols;
} System;

typedef struct {
    index_t unit;
    int phase;
    int status;
    index_t index;
} Stop;

static void gather(double *inp, const double *out, const index_t *dst, const index_t *src, size_t n) {
    size_t j;
    for (j = 0; j < n; j++) inp[dst[j]] = out[src[j]];
}

static int stopped(Stop *stop, size_t unit, int phase, int status, size_t index) {
    stop->unit = (index_t)unit;
    stop->phase = phase;
    stop->status = status;
    stop->index = (index_t)index;
    return 1;
}

static int step_unit(const System *s, size_t u, double t, double h, Stop *stop) {
    const Unit *f = &s->units[u];
    int status;
    size_t j;
    if (!s->jacobi) gather(s->inp, s->out, f->gather_dst, f->gather_src, f->n_gather);
    if (f->n_in) {
        status = f->set_real(f->component, f->in_vr, f->n_in, f->in);
        if (status > WARNING_STATUS) return stopped(stop, u, STOP_SET, status, 0);
    }
    status = f->do_step(f->component, t, h, 1);
    if (status > WARNING_STATUS) return stopped(stop, u, STOP_STEP, status, 0);
    if (f->n_out) {
        status = f->get_real(f->component, f->out_vr, f->n_out, f->out);
        if (status > WARNING_STATUS) return stopped(stop, u, STOP_GET, status, 0);
    }
    for (j = 0; j < f->n_checked; j++)
        if (!isfinite(f->out[j])) return stopped(stop, u, STOP_NOT_FINITE, 0, j);
    return 0;
}

/* Steps 0..n-1 of a chunk (see the file comment); returns the number completed, stop->phase = STOP_NONE if all. */
index_t run_steps(const System *s, index_t n, const double *times, double h, const double *sources, double *rows,
                  Stop *stop) {
    index_t k;
    size_t u, j;
    stop->phase = STOP_NONE;
    for (k = 0; k < n; k++) {
        const double *src = sources + (size_t)k * s->n_sources;
        double *row = rows + (size_t)k * s->n_cols;
        for (j = 0; j < s->n_sources; j++) s->inp[s->source_idx[j]] = src[j];
        if (s->jacobi) gather(s->inp, s->out, s->gather_dst, s->gather_src, s->n_gather);
        for (u = 0; u < s->n_units; u++)
            if (step_unit(s, u, times[k], h, stop)) return k;
        memcpy(row, s->row0, sizeof(double) * s->n_cols);
        for (j = 0; j < s->n_rec_out; j++) row[s->rec_out_col[j]] = s->out[s->rec_out_idx[j]];
        for (j = 0; j < s->n_rec_in; j++) row[s->rec_in_col[j]] = s->inp[s->rec_in_idx[j]];
    }
    return n;
}
