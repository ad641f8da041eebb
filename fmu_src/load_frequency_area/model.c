/* Load-frequency plant: one isolated power area with a governor backlash and a generation-rate constraint.
 *
 * The fourth-order linear model of designs/load_frequency.toml (H. Saadat, Power System Analysis, 1999, Ch. 12: an
 * isolated power station with a non-reheat turbine), per unit on the area's base, time in s:
 *
 *   2H d_omega'   = dP_m - D d_omega - dP_L                      generator and load
 *   T_t dP_m'     = P_V_t - dP_m,   |dP_m'| <= grc_rate          non-reheat turbine; generation-rate constraint
 *   T_g dP_V'     = dP_ref - d_omega / R - dP_V                  governor with droop R
 *   int_d_omega'  = d_omega                                      integral of the area control error
 *   P_V_t         = play(dP_V)                                    governor backlash of total width `backlash`
 *
 * The two nonlinearities are those Section III of Ha, Nguyen, Rye, Durrant-Whyte, IEEE Trans. Ind. Electron. 48(1),
 * 2001, names for its load-frequency application ([16]): "governor backlash and generation-rate constraints". The
 * generation-rate constraint (grc_on = 1) clips the rate of the turbine output; the backlash (backlash_on = 1) is the
 * play operator: P_V_t stays where it is until dP_V is backlash/2 away from it, then follows at that distance. With
 * both off, P_V_t = dP_V and the model is exactly the linear one of the design.
 *
 * dP_ref and dP_L are held over each communication step. The states are integrated by the classical fourth-order
 * Runge-Kutta method on equal substeps of at most MAX_SUBSTEP; the right-hand side is Lipschitz continuous (a
 * clip and the play operator evaluated from the substep's starting P_V_t), so no event handling is needed: the
 * kinks where a limit starts or stops acting cost local accuracy only, within a substep.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>

#include "fmu_glue.h"

#define R(name) (data->real[R_##name])
#define INT(name) (data->integer[I_##name])

/* longest integrator substep [s]: 1e-3 s keeps RK4's error on the linear model (eigenvalues up to about 6.4 1/s)
 * near 1e-13 of the states per step */
#define MAX_SUBSTEP 1e-3
#ifndef MAX_SUBSTEPS /* work limit of one communication step; the fuzz build lowers it */
#define MAX_SUBSTEPS 100000000L
#endif

typedef struct {
    double two_h, damping, droop, t_g, t_t, rate, half_play, dp_ref, dp_load;
    int grc, backlash;
} Coefficients;

static Coefficients coefficients(const ModelData *data) {
    Coefficients k;
    k.two_h = 2.0 * R(H);
    k.damping = R(D);
    k.droop = R(R);
    k.t_g = R(T_g);
    k.t_t = R(T_t);
    k.rate = R(grc_rate);
    k.half_play = 0.5 * R(backlash);
    k.dp_ref = R(dP_ref);
    k.dp_load = R(dP_L);
    k.grc = INT(grc_on) == 1;
    k.backlash = INT(backlash_on) == 1;
    return k;
}

/* the play (backlash) operator: the output p moves only as far as keeps it within half_play of the input x */
static double play(const Coefficients *k, double p, double x) {
    if (!k->backlash) return x;
    if (x - p > k->half_play) return x - k->half_play;
    if (p - x > k->half_play) return x + k->half_play;
    return p;
}

/* y = (d_omega, dP_m, dP_V, int_d_omega); p0 = P_V_t at the start of the substep */
static void derivatives(const Coefficients *k, const double y[4], double p0, double dy[4]) {
    const double valve = play(k, p0, y[2]);
    double rate = (valve - y[1]) / k->t_t; /* turbine */
    if (k->grc) rate = fmin(fmax(rate, -k->rate), k->rate); /* generation-rate constraint */
    dy[0] = (y[1] - k->damping * y[0] - k->dp_load) / k->two_h; /* generator and load */
    dy[1] = rate;
    dy[2] = (k->dp_ref - y[0] / k->droop - y[2]) / k->t_g; /* governor with droop */
    dy[3] = y[0];                                           /* integral of the frequency deviation */
}

void model_initialize(ModelData *data) {
    /* at rest at the operating point: every deviation zero */
    R(d_omega) = R(dP_m) = R(dP_V) = R(int_d_omega) = R(P_V_t) = 0.0;
}

void model_calculate_outputs(ModelData *data) {
    (void)data; /* the outputs are the states */
}

int model_validate(const ModelData *data, char msg[MODEL_MSG_LEN]) {
    const double gap = fabs(R(dP_V) - R(P_V_t));
    const double slack = 4.0 * DBL_EPSILON * fmax(fabs(R(dP_V)), fabs(R(P_V_t))); /* rounding of x -+ backlash/2 */
    if (!(isfinite(R(d_omega)) && isfinite(R(dP_m)) && isfinite(R(dP_V)) && isfinite(R(int_d_omega)) &&
          isfinite(R(P_V_t)))) { /* a restored state must be finite */
        snprintf(msg, MODEL_MSG_LEN, "non-finite state d_omega = %g, dP_m = %g, dP_V = %g, int_d_omega = %g, "
                 "P_V_t = %g", R(d_omega), R(dP_m), R(dP_V), R(int_d_omega), R(P_V_t));
        return 1;
    }
    /* and respect the backlash: P_V_t within backlash/2 of dP_V (to rounding), or equal to it without backlash */
    if (INT(backlash_on) == 1 ? !(gap <= 0.5 * R(backlash) + slack) : gap != 0.0) {
        snprintf(msg, MODEL_MSG_LEN, "P_V_t = %.17g is %.17g from dP_V = %.17g, more than the backlash allows",
                 R(P_V_t), gap, R(dP_V));
        return 1;
    }
    return 0;
}

int model_do_step(ModelData *data, double t, double h, char msg[MODEL_MSG_LEN]) {
    const Coefficients k = coefficients(data);
    const double count = ceil(h / MAX_SUBSTEP);
    double y[4], p, dt;
    long n, step;
    int i;
    (void)t;
    if (!(count <= (double)MAX_SUBSTEPS)) {
        snprintf(msg, MODEL_MSG_LEN, "a step of %g s needs more than %ld integrator substeps of %g s", h,
                 MAX_SUBSTEPS, MAX_SUBSTEP);
        return 1;
    }
    n = count < 1.0 ? 1 : (long)count;
    dt = h / (double)n;
    y[0] = R(d_omega);
    y[1] = R(dP_m);
    y[2] = R(dP_V);
    y[3] = R(int_d_omega);
    p = R(P_V_t);
    for (step = 0; step < n; step++) { /* classical Runge-Kutta 4 */
        double k1[4], k2[4], k3[4], k4[4], tmp[4];
        derivatives(&k, y, p, k1);
        for (i = 0; i < 4; i++) tmp[i] = y[i] + 0.5 * dt * k1[i];
        derivatives(&k, tmp, p, k2);
        for (i = 0; i < 4; i++) tmp[i] = y[i] + 0.5 * dt * k2[i];
        derivatives(&k, tmp, p, k3);
        for (i = 0; i < 4; i++) tmp[i] = y[i] + dt * k3[i];
        derivatives(&k, tmp, p, k4);
        for (i = 0; i < 4; i++) y[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        p = play(&k, p, y[2]); /* the backlash output at the end of the substep */
    }
    for (i = 0; i < 4; i++)
        if (!isfinite(y[i])) {
            snprintf(msg, MODEL_MSG_LEN, "non-finite state d_omega = %g, dP_m = %g, dP_V = %g, int_d_omega = %g", y[0],
                     y[1], y[2], y[3]);
            return 1;
        }
    R(d_omega) = y[0];
    R(dP_m) = y[1];
    R(dP_V) = y[2];
    R(int_d_omega) = y[3];
    R(P_V_t) = p;
    return 0;
}
