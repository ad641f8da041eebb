/* Native batch runner: a sequential sampled-data co-simulation master over FMI 2.0 Co-Simulation FMUs.
 *
 * The FMUs stay the units of truth: their own shared libraries are loaded with dlopen and driven only through the
 * fmi2 functions; no model code is linked. What the master does at each communication point k (t_k = times[k]) is
 * not hard-wired: the caller (harness/simulation/native.py) compiles a PLAN from the system, a list of actions executed in
 * order at every k:
 *
 *   SET     fmi2SetReal(fmu, vrs, values of slots)
 *   GET     fmi2GetReal(fmu, vrs) into slots
 *   STEP    fmi2DoStep(fmu, t_k, step) for k < last
 *   RECORD  the record slots are appended to the run's trace
 *
 * An action other than RECORD runs at k if k % period == 0, or, if it has a mask, if mask[k] != 0 (the plan
 * precomputes when an input is set: e.g. an exogenous input only when its value changed, an input fed by a slower
 * component only after that component was due). Slots are doubles; the first n_signals slots are exogenous signals
 * reloaded at each k from a table (signal-major, n_signals x n_points, signal 0 is time), the others hold FMU
 * outputs (0 at the start of each run). Each action carries the label its failure is reported with.
 *
 * For each run of a batch every FMU gets its start values (vr, Real or Integer, value) in the given order, then
 * fmi2SetupExperiment(start 0), fmi2EnterInitializationMode and fmi2ExitInitializationMode; between runs
 * fmi2Reset (a failed reset re-instantiates). A failing FMI call ends that run only: its row gets the status,
 * the number of recorded points and the message "<fmu>: <label> failed at t = <t>" followed by the FMU's last
 * logged lines (or "<fmu> rejected <name> = <value>: <last line>" for a start value the FMU refused).
 *
 * Per-run metrics (computed here on the recorded trace of a complete run, NaN otherwise) follow
 * harness/analysis/metrics.py; see metric_* below. Sums use numpy's pairwise summation so that the results are the same
 * doubles as numpy's; u_hf_power_fraction is computed by a direct DFT of the bins at or below the cutoff and
 * Parseval's theorem for the total (equal to numpy's rFFT result up to rounding, not bit for bit).
 *
 * C99 plus POSIX dlopen. No global mutable state: everything lives in the batch's context.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define LOG_LINES 5
#define LOG_LINE_LEN 512
#define ERROR_LEN 2048

enum { ACT_SET = 1, ACT_GET = 2, ACT_STEP = 3, ACT_RECORD = 4 };
/* Fields of one action in the plan's int table. */
enum { A_KIND, A_FMU, A_PERIOD, A_COUNT, A_OFFSET, A_MASK, A_FIELDS };
enum { RUN_OK = 0, RUN_FAILED = 1, RUN_REJECTED = 2 };
enum { M_SETTLING, M_OVERSHOOT, M_STEADY, M_IAE, M_RMS, M_REACHING, M_MAX_U, M_TV_U, M_HF_U, M_SIGN_S, N_METRICS };
/* Record columns the metrics read, in metric_columns[]. */
enum { C_TIME, C_X, C_X_REF, C_U, C_S, N_METRIC_COLUMNS };

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2ResetTYPE *reset;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
} Api;

/* The log of one instance: the last LOG_LINES lines since instantiation or the last reset. */
typedef struct {
    char lines[LOG_LINES][LOG_LINE_LEN];
    size_t count; /* lines logged so far (the ring holds the last LOG_LINES) */
} Log;

typedef struct {
    void *lib;
    Api api;
    fmi2Component c;
    fmi2CallbackFunctions cb;
    Log log;
    const char *label;     /* the FMU's file name in messages */
    const char *instance;  /* instance name */
    const char *guid;
    const char *resources;
} Unit;

/* ------------------------------------------------------------------------------------------------ logging */

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    static const char *const labels[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    Log *log = (Log *)env;
    char *line;
    (void)name;
    (void)category;
    if (log == NULL) return;
    line = log->lines[log->count % LOG_LINES];
    if ((int)status >= 0 && (int)status <= 5) {
        snprintf(line, LOG_LINE_LEN, "[%s] %s", labels[status], message != NULL ? message : "");
    } else {
        snprintf(line, LOG_LINE_LEN, "[%d] %s", (int)status, message != NULL ? message : "");
    }
    log->count++;
}

/* Append the last logged lines ("\n  " before each) to out, as harness/simulation/fmu.py's Fmu.error does. */
static void append_log(const Log *log, char *out, size_t size) {
    size_t first = log->count > LOG_LINES ? log->count - LOG_LINES : 0, i;
    size_t used = strlen(out);
    if (log->count == 0) {
        snprintf(out + used, size - used, "\n  (the FMU logged nothing)");
        return;
    }
    for (i = first; i < log->count; i++) {
        used = strlen(out);
        if (used + 1 >= size) return;
        snprintf(out + used, size - used, "\n  %s", log->lines[i % LOG_LINES]);
    }
}

/* The shortest decimal form that reads back as x: Python's repr of a float for the times and parameter values
 * of a run (Python switches to exponent form at other magnitudes than %g does, e.g. 1.5e7). */
static void format_double(double x, char *out, size_t size) {
    int precision;
    char *e;
    if (isnan(x)) { snprintf(out, size, "nan"); return; }
    if (isinf(x)) { snprintf(out, size, x > 0 ? "inf" : "-inf"); return; }
    for (precision = 1; precision <= 17; precision++) {
        snprintf(out, size, "%.*g", precision, x);
        if (strtod(out, NULL) == x) break;
    }
    e = strchr(out, 'e');
    if (e == NULL && strchr(out, '.') == NULL && strlen(out) + 2 < size) strcat(out, ".0");
}

/* ------------------------------------------------------------------------------------------------ loading */

static int load_unit(Unit *u, const char *library, char *error, size_t size) {
    u->lib = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    if (u->lib == NULL) {
        snprintf(error, size, "cannot load %s: %s", library, dlerror());
        return 1;
    }
#define SYM(field, name)                                                                   \
    *(void **)(&u->api.field) = dlsym(u->lib, name);                                       \
    if (u->api.field == NULL) {                                                            \
        snprintf(error, size, "%s does not export %s", library, name);                     \
        return 1;                                                                          \
    }
    SYM(instantiate, "fmi2Instantiate")
    SYM(free_instance, "fmi2FreeInstance")
    SYM(setup, "fmi2SetupExperiment")
    SYM(enter_init, "fmi2EnterInitializationMode")
    SYM(exit_init, "fmi2ExitInitializationMode")
    SYM(reset, "fmi2Reset")
    SYM(set_real, "fmi2SetReal")
    SYM(set_integer, "fmi2SetInteger")
    SYM(get_real, "fmi2GetReal")
    SYM(do_step, "fmi2DoStep")
#undef SYM
    return 0;
}

static int instantiate_unit(Unit *u, char *error, size_t size) {
    memset(&u->log, 0, sizeof u->log);
    u->cb.logger = logger;
    u->cb.allocateMemory = calloc;
    u->cb.freeMemory = free;
    u->cb.stepFinished = NULL;
    u->cb.componentEnvironment = &u->log;
    u->c = u->api.instantiate(u->instance, fmi2CoSimulation, u->guid, u->resources, &u->cb, fmi2False, fmi2False);
    if (u->c == NULL) {
        snprintf(error, size, "%s: fmi2Instantiate failed", u->label);
        append_log(&u->log, error, size);
        return 1;
    }
    return 0;
}

/* ------------------------------------------------------------------------------------------------ numpy sums */

/* numpy's pairwise summation of a contiguous float64 array (the order of np.add.reduce / np.sum / np.mean). */
static double pairwise_sum(const double *a, size_t n) {
    if (n < 8) {
        double res = 0.0;
        size_t i;
        for (i = 0; i < n; i++) res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8], res;
        size_t i, j;
        for (j = 0; j < 8; j++) r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8) {
            for (j = 0; j < 8; j++) r[j] += a[i + j];
        }
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) res += a[i];
        return res;
    } else {
        size_t n2 = n / 2;
        n2 -= n2 % 8;
        return pairwise_sum(a, n2) + pairwise_sum(a + n2, n - n2);
    }
}

/* np.sum of a whole contiguous array: the add reduction adds the pairwise sum of all elements to 0.0 (numpy 2.x
 * hands a contiguous operand to the inner loop in one piece; checked against np.sum up to 50,001 elements). */
static double np_sum(const double *a, size_t n) { return 0.0 + pairwise_sum(a, n); }

/* Python's max(a, b): b only if b > a (so a NaN b is ignored and a NaN a is kept). */
static double py_max(double a, double b) { return b > a ? b : a; }

/* ------------------------------------------------------------------------------------------------ metrics */

typedef struct {
    size_t start, stop;
} Segment;

#define SETTLING_BAND 0.02
#define REACHING_BAND 0.02
#define HF_CUTOFF_HZ 20.0
#define MIN_SEGMENT_SAMPLES 10
#define STEADY_STATE_SHARE 0.1

/* metrics.segments: maximal index ranges of constant x_ref, at least MIN_SEGMENT_SAMPLES long. */
static size_t find_segments(const double *x_ref, size_t n, Segment *out) {
    size_t count = 0, start = 0, k;
    for (k = 1; k <= n; k++) {
        if (k == n || x_ref[k] != x_ref[k - 1]) {
            if (k - start >= MIN_SEGMENT_SAMPLES) {
                out[count].start = start;
                out[count].stop = k;
                count++;
            }
            start = k;
        }
    }
    return count;
}

static double sign_of(double v) { return v > 0 ? 1.0 : (v < 0 ? -1.0 : (v == 0 ? 0.0 : v)); }

/* Every metric of harness/analysis/metrics.py's compute_metrics; work holds at least n doubles. */
static void compute_metrics(const double *t, const double *x, const double *x_ref, const double *u, const double *s,
                            size_t n, Segment *seg, double *work, const double *cos_table, const double *sin_table,
                            double *m) {
    size_t n_seg = find_segments(x_ref, n, seg), i, k;
    double settling = 0.0, over = 0.0, steady = 0.0, reaching = 0.0, duration = t[n - 1] - t[0];
    int settling_inf = 0, reaching_inf = 0;
    for (i = 0; i < n_seg; i++) {
        size_t a = seg[i].start, b = seg[i].stop, len = b - a, tail;
        double target = x_ref[a], step = target - x[a], s0 = fabs(s[a]);
        if (step != 0.0) { /* settling_time and overshoot: segments with a non-zero step */
            double band = SETTLING_BAND * fabs(step), beyond = -INFINITY, sgn = sign_of(step);
            size_t last_outside = len; /* none */
            for (k = a; k < b; k++) {
                double e = (x[k] - target) * sgn;
                if (fabs(x[k] - target) > band) last_outside = k - a;
                if (isnan(beyond) || isnan(e) || e > beyond) beyond = isnan(beyond) ? beyond : e; /* np.max */
            }
            if (last_outside != len && !settling_inf) {
                if (last_outside == len - 1) settling_inf = 1; /* settling_time returns inf at the first such */
                else settling = py_max(settling, t[a + last_outside + 1] - t[a]);
            }
            over = py_max(over, 100.0 * beyond / fabs(step));
        }
        /* steady_state_error: mean |x - x_ref| over the last share of the segment */
        tail = (size_t)rint(STEADY_STATE_SHARE * (double)len);
        if (tail < 1) tail = 1;
        for (k = 0; k < tail; k++) work[k] = fabs(x[b - tail + k] - x_ref[b - tail + k]);
        steady = py_max(steady, np_sum(work, tail) / (double)tail);
        /* reaching_time: first sample with |s| <= band * |s(start)| */
        if (s0 != 0.0 && !reaching_inf) {
            for (k = a; k < b; k++) {
                if (fabs(s[k]) <= REACHING_BAND * s0) break;
            }
            if (k == b) reaching_inf = 1;
            else reaching = py_max(reaching, t[k] - t[a]);
        }
    }
    m[M_SETTLING] = settling_inf ? INFINITY : settling;
    m[M_OVERSHOOT] = over;
    m[M_STEADY] = steady;
    m[M_REACHING] = reaching_inf ? INFINITY : reaching;
    /* iae: np.trapezoid(|x - x_ref|, t) = sum of d * (y[1:] + y[:-1]) / 2.0 */
    for (k = 0; k + 1 < n; k++) {
        double d = t[k + 1] - t[k];
        work[k] = d * (fabs(x[k + 1] - x_ref[k + 1]) + fabs(x[k] - x_ref[k])) / 2.0;
    }
    m[M_IAE] = np_sum(work, n - 1);
    /* rms_error: sqrt(mean((x - x_ref)**2)) */
    for (k = 0; k < n; k++) work[k] = (x[k] - x_ref[k]) * (x[k] - x_ref[k]);
    m[M_RMS] = sqrt(np_sum(work, n) / (double)n);
    /* max_abs_u: np.max(|u|), NaN propagates */
    m[M_MAX_U] = fabs(u[0]);
    for (k = 1; k < n && !isnan(m[M_MAX_U]); k++) {
        double v = fabs(u[k]);
        if (isnan(v) || v > m[M_MAX_U]) m[M_MAX_U] = v;
    }
    /* u_total_variation: sum |diff(u)| / duration */
    for (k = 0; k + 1 < n; k++) work[k] = fabs(u[k + 1] - u[k]);
    m[M_TV_U] = np_sum(work, n - 1) / duration;
    /* s_sign_changes: sign changes between consecutive non-zero samples / duration */
    {
        double previous = 0.0, changes = 0.0;
        int have = 0;
        for (k = 0; k < n; k++) {
            double sg;
            if (s[k] == 0.0) continue;
            sg = sign_of(s[k]);
            if (have && sg - previous != 0.0) changes += 1.0; /* NaN != 0 counts, as np.count_nonzero does */
            previous = sg;
            have = 1;
        }
        m[M_SIGN_S] = changes / duration;
    }
    /* u_hf_power_fraction: share of the periodogram of u - mean(u) above HF_CUTOFF_HZ (bins 1..n/2). The total is
     * sum_{k=1}^{n/2} P_k = (n sum c^2 - P_0 - P_{n/2}) / 2 + P_{n/2} (the last term only for even n) by
     * Parseval; the bins at or below the cutoff are summed by direct DFT (cos/sin of 2 pi j k / n tabulated). */
    {
        double mean_u = np_sum(u, n) / (double)n, energy, p0, p_nyquist = 0.0, total, low = 0.0, unit;
        size_t n_half = n / 2;
        for (k = 0; k < n; k++) work[k] = (u[k] - mean_u) * (u[k] - mean_u);
        energy = np_sum(work, n);
        for (k = 0; k < n; k++) work[k] = u[k] - mean_u;
        p0 = np_sum(work, n);
        p0 *= p0;
        if (n % 2 == 0) {
            double alt = 0.0;
            for (k = 0; k < n; k++) alt += (k % 2 == 0) ? work[k] : -work[k];
            p_nyquist = alt * alt;
        }
        total = ((double)n * energy - p0 - p_nyquist) / 2.0 + p_nyquist;
        unit = 1.0 / ((double)n * (t[1] - t[0])); /* np.fft.rfftfreq: k * (1 / (n d)) */
        for (i = 1; i <= n_half && (double)i * unit <= HF_CUTOFF_HZ; i++) {
            double re = 0.0, im = 0.0;
            size_t idx = 0;
            for (k = 0; k < n; k++) {
                re += work[k] * cos_table[idx];
                im -= work[k] * sin_table[idx];
                idx += i;
                if (idx >= n) idx -= n;
            }
            low += re * re + im * im;
        }
        if (energy == 0.0) {
            m[M_HF_U] = 0.0;
        } else {
            double high = total - low;
            m[M_HF_U] = (high < 0.0 ? 0.0 : high) / total;
        }
    }
}

/* ------------------------------------------------------------------------------------------------ the batch */

/* Format "<fmu>: <label> failed at t = <t>" plus the FMU's log into error. */
static void call_failed(const Unit *u, const char *label, double t, char *error, size_t size) {
    char number[40];
    format_double(t, number, sizeof number);
    snprintf(error, size, "%s: %s failed at t = %s", u->label, label, number);
    append_log(&u->log, error, size);
}

/* Start one run of every FMU: reset (after the first run), start values, setup, initialization. */
static int start_run(Unit *units, int n_fmus, int first_run, const int *start_offset, const int *start_count,
                     const unsigned *start_vr, const int *start_integer, const double *start_value,
                     const char *const *start_name, char *error, size_t size) {
    int f, i;
    for (f = 0; f < n_fmus; f++) {
        Unit *u = &units[f];
        if (!first_run) {
            memset(&u->log, 0, sizeof u->log);
            if (u->c == NULL || u->api.reset(u->c) >= fmi2Discard) {
                if (u->c != NULL) u->api.free_instance(u->c);
                u->c = NULL;
                if (instantiate_unit(u, error, size)) return RUN_FAILED;
            }
        }
    }
    for (f = 0; f < n_fmus; f++) {
        Unit *u = &units[f];
        for (i = start_offset[f]; i < start_offset[f] + start_count[f]; i++) {
            fmi2Status status;
            if (start_integer[i]) {
                fmi2Integer value = (fmi2Integer)start_value[i];
                status = u->api.set_integer(u->c, &start_vr[i], 1, &value);
            } else {
                status = u->api.set_real(u->c, &start_vr[i], 1, &start_value[i]);
            }
            if (status >= fmi2Discard) {
                char number[40];
                if (start_integer[i]) snprintf(number, sizeof number, "%d", (int)start_value[i]);
                else format_double(start_value[i], number, sizeof number);
                snprintf(error, size, "%s rejected %s = %s: %s", u->label, start_name[i], number,
                         u->log.count ? u->log.lines[(u->log.count - 1) % LOG_LINES] : "no message");
                return RUN_REJECTED;
            }
        }
        if (u->api.setup(u->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) >= fmi2Discard) {
            call_failed(u, "setupExperiment", 0.0, error, size);
            return RUN_FAILED;
        }
        if (u->api.enter_init(u->c) >= fmi2Discard) {
            call_failed(u, "enterInitializationMode", 0.0, error, size);
            return RUN_FAILED;
        }
        if (u->api.exit_init(u->c) >= fmi2Discard) {
            call_failed(u, "exitInitializationMode", 0.0, error, size);
            return RUN_FAILED;
        }
    }
    return RUN_OK;
}

/* Run the plan once (the FMUs initialized); returns RUN_OK or RUN_FAILED with error set, and the number of
 * recorded points in *recorded. */
static int run_plan(Unit *units, int n_actions, const int *actions, const unsigned *action_vr,
                    const int *action_slot, const double *action_step, const char *const *action_label,
                    const unsigned char *masks, int n_points, const double *signals, int n_signals, double *slots,
                    const int *record_slot, int n_record, double *trace, int *recorded, char *error, size_t size) {
    int k, a, i, last = n_points - 1;
    size_t n_rec = (size_t)n_record;
    *recorded = 0;
    for (k = 0; k < n_points; k++) {
        double t = signals[k]; /* signal 0 is time */
        for (i = 0; i < n_signals; i++) slots[i] = signals[(size_t)i * (size_t)n_points + (size_t)k];
        for (a = 0; a < n_actions; a++) {
            const int *act = actions + (size_t)a * A_FIELDS;
            const unsigned *vr = action_vr + act[A_OFFSET];
            const int *slot = action_slot + act[A_OFFSET];
            Unit *u = act[A_FMU] >= 0 ? &units[act[A_FMU]] : NULL;
            double values[64];
            int n = act[A_COUNT], failed = 0;
            if (act[A_KIND] == ACT_RECORD) {
                for (i = 0; i < n_record; i++) trace[(size_t)k * n_rec + (size_t)i] = slots[record_slot[i]];
                *recorded = k + 1;
                continue;
            }
            if (act[A_MASK] >= 0 ? masks[(size_t)act[A_MASK] * (size_t)n_points + (size_t)k] == 0
                                 : k % act[A_PERIOD] != 0)
                continue;
            switch (act[A_KIND]) {
            case ACT_SET:
                for (i = 0; i < n; i++) values[i] = slots[slot[i]];
                failed = u->api.set_real(u->c, vr, (size_t)n, values) >= fmi2Discard;
                break;
            case ACT_GET:
                failed = u->api.get_real(u->c, vr, (size_t)n, values) >= fmi2Discard;
                if (!failed) {
                    for (i = 0; i < n; i++) slots[slot[i]] = values[i];
                }
                break;
            case ACT_STEP:
                if (k < last) failed = u->api.do_step(u->c, t, action_step[a], fmi2True) >= fmi2Discard;
                break;
            default:
                snprintf(error, size, "plan: unknown action kind %d", act[A_KIND]);
                return RUN_FAILED;
            }
            if (failed) {
                call_failed(u, action_label[a], t, error, size);
                return RUN_FAILED;
            }
        }
    }
    return RUN_OK;
}

/* Check the plan's tables before anything runs; 0 if sound. */
static int check_plan(int n_fmus, int n_actions, const int *actions, int n_masks, int n_slots, const int *action_slot,
                      int n_signals, const int *record_slot, int n_record, const int *metric_columns, char *error,
                      size_t size) {
    int a, i;
    if (n_signals < 1 || n_slots < n_signals || n_record < 0) {
        snprintf(error, size, "plan: needs the time signal and n_slots >= n_signals");
        return 1;
    }
    for (a = 0; a < n_actions; a++) {
        const int *act = actions + (size_t)a * A_FIELDS;
        if (act[A_KIND] < ACT_SET || act[A_KIND] > ACT_RECORD || act[A_PERIOD] < 1 || act[A_COUNT] < 0 ||
            act[A_COUNT] > 64 || act[A_OFFSET] < 0 || act[A_MASK] < -1 || act[A_MASK] >= n_masks ||
            (act[A_KIND] != ACT_RECORD && (act[A_FMU] < 0 || act[A_FMU] >= n_fmus))) {
            snprintf(error, size, "plan: action %d is malformed", a);
            return 1;
        }
        for (i = 0; i < act[A_COUNT] && act[A_KIND] != ACT_STEP; i++) {
            int s = action_slot[act[A_OFFSET] + i];
            if (s < 0 || s >= n_slots || (act[A_KIND] == ACT_GET && s < n_signals)) {
                snprintf(error, size, "plan: action %d uses slot %d out of range", a, s);
                return 1;
            }
        }
    }
    for (i = 0; i < n_record; i++) {
        if (record_slot[i] < 0 || record_slot[i] >= n_slots) {
            snprintf(error, size, "plan: record slot %d out of range", record_slot[i]);
            return 1;
        }
    }
    if (metric_columns != NULL) {
        for (i = 0; i < N_METRIC_COLUMNS; i++) {
            if (metric_columns[i] < 0 || metric_columns[i] >= n_record) {
                snprintf(error, size, "plan: metric column %d out of range", metric_columns[i]);
                return 1;
            }
        }
    }
    return 0;
}

/* The entry point; returns 0 if the batch ran (each run's own outcome is in status/recorded/errors), else 1 with
 * batch_error set (the FMUs could not be loaded or instantiated, the plan is malformed, out of memory).
 *
 *   fmu_libraries, fmu_guids, fmu_resources, fmu_labels, fmu_instances   n_fmus each
 *   actions [n_actions * A_FIELDS], action_vr / action_slot (indexed by A_OFFSET), action_step, action_label
 *   masks [n_masks * n_points] (indexed by A_MASK)
 *   signals [n_signals * n_points] (signal 0 is time), n_slots (>= n_signals)
 *   record_slot [n_record]; metric_columns [N_METRIC_COLUMNS] (record columns of time, x, x_ref, u, s) or NULL
 *   per run r and FMU f: start values start_* [start_offset[r*n_fmus+f] .. + start_count[r*n_fmus+f])
 *   outputs per run: status [n_runs], recorded [n_runs], metrics [n_runs * N_METRICS] (NaN unless complete),
 *   errors [n_runs * error_len] (NUL-terminated); the trace of run r (n_points x n_record, NaN after the recorded
 *   points) goes to traces + trace_index[r] * n_points * n_record if trace_index[r] >= 0 (both may be NULL). */
int runner_run_batch(int n_fmus, const char *const *fmu_libraries, const char *const *fmu_guids,
                     const char *const *fmu_resources, const char *const *fmu_labels,
                     const char *const *fmu_instances, int n_actions, const int *actions, const unsigned *action_vr,
                     const int *action_slot, const double *action_step, const char *const *action_label,
                     int n_masks, const unsigned char *masks, int n_points, int n_signals, const double *signals, int n_slots, int n_record,
                     const int *record_slot, const int *metric_columns, int n_runs, const int *start_offset,
                     const int *start_count, const unsigned *start_vr, const int *start_integer,
                     const double *start_value, const char *const *start_name, int *status, int *recorded,
                     double *metrics, char *errors, int error_len, const int *trace_index, double *traces,
                     char *batch_error,
                     int batch_error_len) {
    Unit *units = NULL;
    double *slots = NULL, *trace = NULL, *work = NULL, *columns = NULL, *cos_table = NULL, *sin_table = NULL;
    Segment *segments = NULL;
    size_t size = (size_t)batch_error_len, err_len = (size_t)error_len;
    int f, r, result = 1;
    if (batch_error == NULL || batch_error_len < 1) return 1;
    batch_error[0] = '\0';
    if (n_fmus < 1 || n_actions < 1 || n_points < 2 || n_runs < 0 || error_len < 64) {
        snprintf(batch_error, size, "runner_run_batch: bad sizes");
        return 1;
    }
    if (check_plan(n_fmus, n_actions, actions, n_masks, n_slots, action_slot, n_signals, record_slot, n_record,
                   metric_columns, batch_error, size))
        return 1;
    units = calloc((size_t)n_fmus, sizeof *units);
    slots = calloc((size_t)n_slots, sizeof *slots);
    trace = calloc((size_t)n_points * (size_t)(n_record > 0 ? n_record : 1), sizeof *trace);
    work = calloc((size_t)n_points, sizeof *work);
    columns = calloc((size_t)n_points * N_METRIC_COLUMNS, sizeof *columns);
    cos_table = calloc((size_t)n_points, sizeof *cos_table);
    sin_table = calloc((size_t)n_points, sizeof *sin_table);
    segments = calloc((size_t)n_points, sizeof *segments);
    if (!units || !slots || !trace || !work || !columns || !cos_table || !sin_table || !segments) {
        snprintf(batch_error, size, "runner_run_batch: out of memory");
        goto done;
    }
    {
        int k;
        const double two_pi = 6.283185307179586476925286766559;
        for (k = 0; k < n_points; k++) {
            cos_table[k] = cos(two_pi * (double)k / (double)n_points);
            sin_table[k] = sin(two_pi * (double)k / (double)n_points);
        }
    }
    for (f = 0; f < n_fmus; f++) {
        units[f].label = fmu_labels[f];
        units[f].instance = fmu_instances[f];
        units[f].guid = fmu_guids[f];
        units[f].resources = fmu_resources != NULL ? fmu_resources[f] : NULL;
        if (load_unit(&units[f], fmu_libraries[f], batch_error, size)) goto done;
        if (instantiate_unit(&units[f], batch_error, size)) goto done;
    }
    for (r = 0; r < n_runs; r++) {
        char *error = errors + (size_t)r * err_len;
        double *m = metrics + (size_t)r * N_METRICS;
        int i, outcome;
        error[0] = '\0';
        recorded[r] = 0;
        for (i = 0; i < N_METRICS; i++) m[i] = NAN;
        for (i = 0; i < n_slots; i++) slots[i] = 0.0;
        outcome = start_run(units, n_fmus, r == 0, start_offset + (size_t)r * (size_t)n_fmus,
                            start_count + (size_t)r * (size_t)n_fmus, start_vr, start_integer, start_value,
                            start_name, error, err_len);
        if (outcome == RUN_OK) {
            outcome = run_plan(units, n_actions, actions, action_vr, action_slot, action_step, action_label,
                               masks, n_points, signals, n_signals, slots, record_slot, n_record, trace,
                               &recorded[r], error, err_len);
        }
        status[r] = outcome;
        if (traces != NULL && trace_index != NULL && trace_index[r] >= 0 && n_record > 0) {
            size_t cells = (size_t)n_points * (size_t)n_record, c;
            double *out = traces + (size_t)trace_index[r] * cells;
            for (c = 0; c < cells; c++) out[c] = c < (size_t)recorded[r] * (size_t)n_record ? trace[c] : NAN;
        }
        if (outcome == RUN_OK && metric_columns != NULL) {
            size_t n = (size_t)n_points, k;
            double *cols[N_METRIC_COLUMNS];
            for (i = 0; i < N_METRIC_COLUMNS; i++) {
                cols[i] = columns + (size_t)i * n;
                for (k = 0; k < n; k++) cols[i][k] = trace[k * (size_t)n_record + (size_t)metric_columns[i]];
            }
            compute_metrics(cols[C_TIME], cols[C_X], cols[C_X_REF], cols[C_U], cols[C_S], n, segments, work,
                            cos_table, sin_table, m);
        }
    }
    result = 0;
done:
    for (f = 0; f < n_fmus && units != NULL; f++) {
        if (units[f].c != NULL) units[f].api.free_instance(units[f].c);
        if (units[f].lib != NULL) dlclose(units[f].lib);
    }
    free(units);
    free(slots);
    free(trace);
    free(work);
    free(columns);
    free(cos_table);
    free(sin_table);
    free(segments);
    return result;
}

/* np.sum of a contiguous float64 array as this runner computes it (exported for the tests of the metrics). */
double runner_np_sum(const double *a, size_t n) { return np_sum(a, n); }
