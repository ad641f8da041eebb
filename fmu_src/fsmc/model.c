/* FSMC controller physics: the single-input fuzzy sliding-mode law of Section III-B for the third-order axis
 * model (29). Equation numbers are those of Ha, Nguyen, Rye, Durrant-Whyte, IEEE Trans. Ind. Electron. 48(1), 2001.
 *
 *   e = (x - x_ref, v - v_ref, a - a_ref)
 *   u = sat(u_eq + u_sw + u_fuzzy, u_max)
 *
 * The law is memoryless except for s latched at each fmi2DoStep (Delta s of (24)).
 */
#include <math.h>
#include <stdio.h>

#include "fmu_glue.h"

#define R(name) (data->real[R_##name])

static double sgn(double value) { return (value > 0) - (value < 0); }

static double sat(double value) { return value > 1.0 ? 1.0 : (value < -1.0 ? -1.0 : value); }

/* (32) switching function s = e3 + c2 e2 + c1 e1 */
static double sliding_function(const ModelData *data) {
    double e1 = R(x) - R(x_ref), e2 = R(v) - R(v_ref), e3 = R(a) - R(a_ref);
    return e3 + R(c2) * e2 + R(c1) * e1;
}

/* (24) fuzzy weighting factor from |s| and the per-sample change Delta s; (25) where s*Delta s = 0. */
static double fuzzy_gamma(const ModelData *data, double s, int use_delta) {
    double large_s = 1.0 - exp(-fabs(s) / R(sigma_s)); /* (22a) mu_s_large */
    double ds, s_ds;
    if (!use_delta || data->internal[S_has_prev] == 0.0) return R(gamma_m) * large_s; /* (25) */
    ds = s - data->internal[S_s_prev];
    s_ds = s * ds;
    if (s_ds > 0) return R(gamma_m) * large_s * (1.0 - exp(-fabs(ds) / R(sigma_ds))); /* (24), deviating */
    if (s_ds < 0) return R(gamma_m) * large_s * exp(-fabs(ds) / R(sigma_ds));         /* (24), approaching */
    return R(gamma_m) * large_s;                                                       /* (25) */
}

void model_calculate_outputs(ModelData *data) {
    const double b = R(b_hat);
    const double e1 = R(x) - R(x_ref), e2 = R(v) - R(v_ref), e3 = R(a) - R(a_ref);
    const double s = sliding_function(data);
    /* (33) equivalent control gain K_E = b^-1 [-a1, c1 - a2, c2 - a3] */
    const double k_e1 = -R(a1_hat) / b, k_e2 = (R(c1) - R(a2_hat)) / b, k_e3 = (R(c2) - R(a3_hat)) / b;
    /* (34) equivalent control u_E + u_d = -K_E e + u_d */
    const double u_eq = (R(a1_hat) * R(x) + (R(a2_hat) - R(c1)) * R(v) + (R(a3_hat) - R(c2)) * R(a) +
                         R(c1) * R(v_ref) + R(c2) * R(a_ref)) / b;
    /* (35) switching control; b_hat > 0 is enforced, so sat(s/phi_bl) is the boundary-layer form of sgn(b_hat s) */
    const double gain_sw = (R(v_bound) + (R(delta1) + R(epsilon) * fabs(k_e1)) * fabs(e1) +
                            (R(delta2) + R(epsilon) * fabs(k_e2)) * fabs(e2) +
                            (R(delta3) + R(epsilon) * fabs(k_e3)) * fabs(e3)) / (1.0 - R(epsilon));
    const double direction = R(phi_bl) > 0 ? sat(s / R(phi_bl)) : sgn(b * s);
    const double u_sw = -gain_sw * direction;
    double u_fuzzy = 0.0;
    switch (data->integer[I_fuzzy_mode]) {
    case 1: u_fuzzy = -R(u_Fm) * tanh(b * s / R(sigma_phi)); break;    /* (36), i.e. (27) with phi = b_hat s (15) */
    case 2: u_fuzzy = -fuzzy_gamma(data, s, 1) * b * s; break;          /* (21) with gamma from (24) */
    case 3: u_fuzzy = -fuzzy_gamma(data, s, 0) * b * s; break;          /* (21) with gamma from (25) */
    default: break;                                                     /* 0: plain SMC (13) + (35) */
    }
    R(s) = s;
    R(u_eq) = u_eq;
    R(u_sw) = u_sw;
    R(u_fuzzy) = u_fuzzy;
    /* (28) u = u_E + u_S + u_F, saturated to the valve's range */
    R(u) = fmin(fmax(u_eq + u_sw + u_fuzzy, -R(u_max)), R(u_max));
}

void model_initialize(ModelData *data) { (void)data; }

int model_validate(const ModelData *data, char msg[MODEL_MSG_LEN]) {
    (void)data;
    (void)msg;
    return 0; /* every constraint is a per-variable bound in model.toml */
}

int model_do_step(ModelData *data, double t, double h, char msg[MODEL_MSG_LEN]) {
    (void)t;
    (void)h;
    (void)msg;
    /* latch s for Delta s in (24) at the next sample */
    data->internal[S_s_prev] = sliding_function(data);
    data->internal[S_has_prev] = 1.0;
    return 0;
}
