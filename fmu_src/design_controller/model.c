/* FSMC of Section II for a linear plant (1) with DIM_n states and DIM_m inputs, built per design file.
 * Equation numbers are those of Ha, Nguyen, Rye, Durrant-Whyte, IEEE Trans. Ind. Electron. 48(1), 2001.
 *
 *   e = x - x_ref,  u = sat(u_op + u_eq + u_sw + u_fuzzy, u_max)   (28)
 *
 * The design's linear model is about the operating point (x_op, u_op): the law acts on the deviations x - x_op and
 * x_ref - x_op (their difference is e) and its sum is added to u_op; u_max bounds the absolute u (an actuator limit).
 *
 * K_E, CB and (CB)^-1 C are computed from the parameters A, B, C at initialization; the law is memoryless except for
 * s latched at each fmi2DoStep (Delta s of (24)).
 */
#include <math.h>
#include <stdio.h>

#include "fmu_glue.h"
#include "linalg.h"

#define N DIM_n
#define M DIM_m
#define REAL(name) (data->real + R_##name)
#define INTERNAL(name) (data->internal + S_##name)
/* smallest reciprocal condition number of CB accepted at initialization */
#define RCOND_MIN 1e-12

typedef char sizes_fit[(M >= 1 && M < N && N <= 20) ? 1 : -1];

static double sgn(double value) { return (value > 0) - (value < 0); }

static double sat(double value) { return value > 1.0 ? 1.0 : (value < -1.0 ? -1.0 : value); }

/* (24) weighting factor from |s_j| and Delta s_j; (25) where s_j Delta s_j = 0 or without Delta s (fuzzy_mode 3) */
static double fuzzy_gamma(const ModelData *data, int j, double s, int use_delta) {
    const double gamma_m = REAL(gamma_m)[j], large_s = 1.0 - exp(-fabs(s) / REAL(sigma_s)[j]); /* (22a) */
    double ds, s_ds;
    if (!use_delta || *INTERNAL(has_prev) == 0.0) return gamma_m * large_s; /* (25) */
    ds = s - INTERNAL(s_prev)[j];
    s_ds = s * ds;
    if (s_ds > 0) return gamma_m * large_s * (1.0 - exp(-fabs(ds) / REAL(sigma_ds)[j])); /* (24), deviating */
    if (s_ds < 0) return gamma_m * large_s * exp(-fabs(ds) / REAL(sigma_ds)[j]);         /* (24), approaching */
    return gamma_m * large_s;                                                             /* (25) */
}

/* (4) s = C e */
static void sliding_function(const ModelData *data, double s[M]) {
    int i, j;
    for (j = 0; j < M; j++) {
        s[j] = 0.0;
        for (i = 0; i < N; i++) s[j] += REAL(C)[j * N + i] * (REAL(x)[i] - REAL(x_ref)[i]);
    }
}

void model_calculate_outputs(ModelData *data) {
    const double epsilon = *REAL(epsilon);
    const double *k_e = REAL(K_E), *cb = INTERNAL(CB), *cb_inv_c = INTERNAL(CB_inv_C);
    double e[N], tracking[N], s[M];
    int i, j, k;
    for (i = 0; i < N; i++) {
        e[i] = REAL(x)[i] - REAL(x_ref)[i];
        tracking[i] = REAL(dx_ref)[i]; /* dx_ref - A (x_ref - x_op): the reference as a deviation */
        for (k = 0; k < N; k++) tracking[i] -= REAL(A)[i * N + k] * (REAL(x_ref)[k] - REAL(x_op)[k]);
    }
    sliding_function(data, s);
    for (j = 0; j < M; j++) {
        double phi = 0.0, u_eq = 0.0, gain = REAL(upsilon)[j], u_fuzzy = 0.0, direction, u_sw;
        for (k = 0; k < M; k++) phi += cb[k * M + j] * s[k]; /* (15) phi_j = s^T C b_j */
        /* (8)-(9) u_E = -K_E e, plus (CB)^-1 C (dx_ref - A x_ref) that keeps s' = 0 along the reference (7) */
        for (i = 0; i < N; i++) u_eq += -k_e[j * N + i] * e[i] + cb_inv_c[j * N + i] * tracking[i];
        if (data->integer[I_switching_mode] == 0) { /* (14) with |e_i| for |x_i|; else (16): upsilon_j alone */
            for (i = 0; i < N; i++) gain += (REAL(delta)[i] + epsilon * fabs(k_e[j * N + i])) * fabs(e[i]);
            gain /= 1.0 - epsilon;
        }
        direction = REAL(phi_bl)[j] > 0 ? sat(phi / REAL(phi_bl)[j]) : sgn(phi);
        u_sw = -gain * direction;
        switch (data->integer[I_fuzzy_mode]) {
        case 1: u_fuzzy = -REAL(u_Fm)[j] * tanh(phi / REAL(sigma_phi)[j]); break; /* (27) */
        case 2: u_fuzzy = -fuzzy_gamma(data, j, s[j], 1) * phi; break;            /* (21) with (24) */
        case 3: u_fuzzy = -fuzzy_gamma(data, j, s[j], 0) * phi; break;            /* (21) with (25) */
        default: break;                                                          /* 0: SMC (13) */
        }
        REAL(s)[j] = s[j];
        REAL(phi)[j] = phi;
        REAL(u_eq)[j] = u_eq;
        REAL(u_sw)[j] = u_sw;
        REAL(u_fuzzy)[j] = u_fuzzy;
        /* (28) u = u_E + u_S + u_F about the operating point's u_op, saturated */
        REAL(u)[j] = fmin(fmax(REAL(u_op)[j] + (u_eq + u_sw + u_fuzzy), -REAL(u_max)[j]), REAL(u_max)[j]);
    }
}

/* CB, (CB)^-1 C and (9) K_E = (CB)^-1 C A from the parameters; K_E = 0 if CB is singular (validate reports it). */
void model_initialize(ModelData *data) {
    double cb_inv[M * M];
    double *cb = INTERNAL(CB), *cb_inv_c = INTERNAL(CB_inv_C), *k_e = REAL(K_E);
    int i, j, k;
    for (j = 0; j < M; j++)
        for (k = 0; k < M; k++) {
            cb[j * M + k] = 0.0;
            for (i = 0; i < N; i++) cb[j * M + k] += REAL(C)[j * N + i] * REAL(B)[i * M + k];
        }
    *INTERNAL(rcond_CB) = linalg_inverse(M, cb, cb_inv);
    if (!(*INTERNAL(rcond_CB) >= RCOND_MIN)) {
        for (k = 0; k < M * N; k++) cb_inv_c[k] = k_e[k] = 0.0;
        return;
    }
    for (j = 0; j < M; j++)
        for (i = 0; i < N; i++) {
            cb_inv_c[j * N + i] = 0.0;
            for (k = 0; k < M; k++) cb_inv_c[j * N + i] += cb_inv[j * M + k] * REAL(C)[k * N + i];
        }
    for (j = 0; j < M; j++)
        for (i = 0; i < N; i++) {
            k_e[j * N + i] = 0.0;
            for (k = 0; k < N; k++) k_e[j * N + i] += cb_inv_c[j * N + k] * REAL(A)[k * N + i];
        }
}

int model_validate(const ModelData *data, char msg[MODEL_MSG_LEN]) {
    if (!(*INTERNAL(rcond_CB) >= RCOND_MIN)) {
        snprintf(msg, MODEL_MSG_LEN, "C B is singular or ill-conditioned (reciprocal condition number %.3g < %g): "
                 "(9) K_E = (CB)^-1 C A does not exist; check the parameters A, B, C", *INTERNAL(rcond_CB), RCOND_MIN);
        return 1;
    }
    return 0;
}

int model_do_step(ModelData *data, double t, double h, char msg[MODEL_MSG_LEN]) {
    double s[M];
    int j;
    (void)t;
    (void)h;
    (void)msg;
    sliding_function(data, s); /* latch s for Delta s in (24) at the next sample */
    for (j = 0; j < M; j++) INTERNAL(s_prev)[j] = s[j];
    *INTERNAL(has_prev) = 1.0;
    return 0;
}
