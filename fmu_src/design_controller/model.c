/* FSMC of Section II for a linear plant (1) with DIM_n states and DIM_m inputs, built per design file.
 * Equation numbers are those of Ha, Nguyen, Rye, Durrant-Whyte, IEEE Trans. Ind. Electron. 48(1), 2001.
 *
 *   e = x - x_ref,  u = sat(u_op + u_eq + u_sw + u_fuzzy, u_max)   (28)
 *
 * The design's linear model is about the operating point (x_op, u_op): the law acts on the deviations x - x_op and
 * x_ref - x_op (their difference is e) and its sum is added to u_op; u_max bounds the absolute u (an actuator limit).
 *
 * K_E, CB and (CB)^-1 C are computed from the parameters A, B, C at initialization; the law is memoryless except for
 * s latched at each fmi2DoStep (Delta s of (24)) and the super-twisting term v (switching_mode 5).
 *
 * switching_mode 2..6 replace the paper's u_sw by a reaching law on s = C e (docs/designs.md): with s' = h(s) for the
 * nominal plant, u_sw = (CB)^-1 h(s), and sw(s_j) = sat(s_j / phi_bl_j) where phi_bl_j > 0, else sgn(s_j):
 *   2 constant rate (Gao and Hung 1993)     h_j = -eta_j sw(s_j)
 *   3 exponential rate                      h_j = -eta_j sw(s_j) - k_j s_j
 *   4 power rate                            h_j = -k_j |s_j|^alpha_j sw(s_j)
 *   5 super-twisting (Levant 1993)          h_j = -k1_j |s_j|^(1/2) sw(s_j) + v_j,  v_j <- v_j - h k2_j sw(s_j) per step
 *   6 discrete-time (Gao, Wang, Homaifa 1995), with Phi = e^(A T_s), Gamma = int_0^T_s e^(A t) dt B:
 *     u = (C Gamma)^-1 (C x_ref,k+1 - C Phi x_k + s_k)  [u_eq: s_k+1 = s_k]
 *       + (C Gamma)^-1 (-q T_s s_k - eps T_s sw(s_k)) [u_sw],  x_ref,k+1 = x_ref,k + T_s dx_ref,k
 *
 * tracking_mode picks x_ref, dx_ref: 0 the inputs; 1 the equilibrium of r for y = C_y x; 2 the reference model
 * x_m' = A_m x_m + B_m r (FMU state, advanced exactly at each doStep) (tracking_reference, docs/designs.md).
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

/* sgn(s_j), or sat(s_j / phi_bl_j) inside a boundary layer phi_bl_j > 0 (the reaching laws, switching_mode 2..6) */
static double reaching_direction(const ModelData *data, int j, double s) {
    const double width = REAL(phi_bl)[j];
    return width > 0 ? sat(s / width) : sgn(s);
}

/* The reaching laws, switching_mode 2..6: u_sw = (CB)^-1 h(s) (modes 2..5) and, for the discrete law (mode 6), its
 * own u_eq and u_sw; x, x_ref, dx_ref are the law's coordinates, s = C (x - x_ref). */
static void reaching_law(const ModelData *data, const double *x, const double *x_ref, const double *dx_ref,
                         const double s[M], double law_eq[M], double law_sw[M]) {
    const int mode = data->integer[I_switching_mode];
    const double *inv = mode == 6 ? INTERNAL(CGamma_inv) : INTERNAL(CB_inv);
    double h[M], reach_eq[M];
    int i, j, k;
    for (j = 0; j < M; j++) {
        const double dir = reaching_direction(data, j, s[j]);
        reach_eq[j] = 0.0;
        switch (mode) {
        case 2: h[j] = -REAL(eta)[j] * dir; break;                                    /* constant rate */
        case 3: h[j] = -REAL(eta)[j] * dir - REAL(k)[j] * s[j]; break;                 /* exponential rate */
        case 4: h[j] = -REAL(k)[j] * pow(fabs(s[j]), REAL(alpha)[j]) * dir; break;     /* power rate */
        case 5: h[j] = -REAL(k1)[j] * sqrt(fabs(s[j])) * dir + INTERNAL(v_st)[j]; break; /* super-twisting */
        default: {                                                                     /* 6: discrete */
            const double T = *REAL(T_s);
            reach_eq[j] = s[j]; /* C x_ref,k+1 - C Phi x_k + s_k */
            for (i = 0; i < N; i++)
                reach_eq[j] += REAL(C)[j * N + i] * (x_ref[i] + T * dx_ref[i]) - INTERNAL(C_Phi)[j * N + i] * x[i];
            h[j] = -REAL(q)[j] * T * s[j] - REAL(eps)[j] * T * dir; /* s_k+1 - s_k of the reaching law */
        }
        }
    }
    for (j = 0; j < M; j++) {
        law_eq[j] = law_sw[j] = 0.0;
        for (k = 0; k < M; k++) {
            law_eq[j] += inv[j * M + k] * reach_eq[k];
            law_sw[j] += inv[j * M + k] * h[k];
        }
    }
}

/* Discrete law (switching_mode 6): C Phi and (C Gamma)^-1 from [[A, B], [0, 0]] T_s; rcond 0 if not computable. */
static void discrete_model(ModelData *data) {
    double aug[(N + M) * (N + M)], ex[(N + M) * (N + M)], c_gamma[M * M];
    const int w = N + M;
    const double T = *REAL(T_s);
    int i, j, k;
    for (k = 0; k < w * w; k++) aug[k] = 0.0;
    for (i = 0; i < N; i++) {
        for (k = 0; k < N; k++) aug[i * w + k] = REAL(A)[i * N + k] * T;
        for (k = 0; k < M; k++) aug[i * w + N + k] = REAL(B)[i * M + k] * T;
    }
    *INTERNAL(rcond_CGamma) = 0.0;
    if (linalg_expm(w, aug, ex)) return;
    for (j = 0; j < M; j++) {
        for (i = 0; i < N; i++) {
            double c_phi = 0.0;
            for (k = 0; k < N; k++) c_phi += REAL(C)[j * N + k] * ex[k * w + i];
            INTERNAL(C_Phi)[j * N + i] = c_phi;
        }
        for (i = 0; i < M; i++) {
            c_gamma[j * M + i] = 0.0;
            for (k = 0; k < N; k++) c_gamma[j * M + i] += REAL(C)[j * N + k] * ex[k * w + N + i];
        }
    }
    *INTERNAL(rcond_CGamma) = linalg_inverse(M, c_gamma, INTERNAL(CGamma_inv));
    if (!(*INTERNAL(rcond_CGamma) >= RCOND_MIN))
        for (k = 0; k < M * M; k++) INTERNAL(CGamma_inv)[k] = 0.0;
    for (k = 0; k < M * N; k++)
        if (!isfinite(INTERNAL(C_Phi)[k])) {
            *INTERNAL(rcond_CGamma) = 0.0;
            INTERNAL(C_Phi)[k] = 0.0;
        }
}

/* The reference the law tracks, by tracking_mode: 0 the inputs x_ref, dx_ref; 1 the equilibrium x_ref = M_x r of
 * [A B; C_y 0] [x_ref; u_ref] = [0; r], dx_ref = 0; 2 the reference model's x_m, dx_ref = A_m x_m + B_m r. */
static void tracking_reference(const ModelData *data, double x_ref[N], double dx_ref[N]) {
    const int mode = data->integer[I_tracking_mode];
    int i, j, k;
    for (i = 0; i < N; i++) {
        if (mode == 0) {
            x_ref[i] = REAL(x_ref)[i];
            dx_ref[i] = REAL(dx_ref)[i];
        } else if (mode == 1) {
            x_ref[i] = dx_ref[i] = 0.0;
            for (j = 0; j < M; j++) x_ref[i] += INTERNAL(M_x)[i * M + j] * REAL(r)[j];
        } else {
            x_ref[i] = INTERNAL(x_m)[i];
            dx_ref[i] = 0.0;
            for (k = 0; k < N; k++) dx_ref[i] += INTERNAL(A_m)[i * N + k] * INTERNAL(x_m)[k];
            for (j = 0; j < M; j++) dx_ref[i] += INTERNAL(B_m)[i * M + j] * REAL(r)[j];
        }
    }
}

/* tracking_mode 1: M_x from the inverse of [A B; C_y 0]; 2: A_m = A - B K_m, B_m = B N with N = (C_y (-A_m)^-1 B)^-1
 * (unit DC gain from r to C_y x_m). rcond_tracking: the reciprocal condition number of the matrix inverted. */
static void tracking_model(ModelData *data) {
    const int mode = data->integer[I_tracking_mode], w = N + M;
    double big[(N + M) * (N + M)], inv[(N + M) * (N + M)], g[M * M], n_gain[M * M];
    int i, j, k;
    *INTERNAL(rcond_tracking) = 1.0;
    if (mode == 1) {
        for (k = 0; k < w * w; k++) big[k] = 0.0;
        for (i = 0; i < N; i++) {
            for (k = 0; k < N; k++) big[i * w + k] = REAL(A)[i * N + k];
            for (j = 0; j < M; j++) big[i * w + N + j] = REAL(B)[i * M + j];
        }
        for (j = 0; j < M; j++)
            for (k = 0; k < N; k++) big[(N + j) * w + k] = REAL(C_y)[j * N + k];
        *INTERNAL(rcond_tracking) = linalg_inverse(w, big, inv);
        for (i = 0; i < N; i++)
            for (j = 0; j < M; j++) INTERNAL(M_x)[i * M + j] = inv[i * w + N + j];
    } else if (mode == 2) {
        for (i = 0; i < N; i++)
            for (k = 0; k < N; k++) {
                big[i * N + k] = REAL(A)[i * N + k];
                for (j = 0; j < M; j++) big[i * N + k] -= REAL(B)[i * M + j] * REAL(K_m)[j * N + k];
                INTERNAL(A_m)[i * N + k] = big[i * N + k];
            }
        *INTERNAL(rcond_tracking) = linalg_inverse(N, big, inv); /* A_m^-1 */
        for (j = 0; j < M; j++)
            for (k = 0; k < M; k++) {
                g[j * M + k] = 0.0; /* C_y (-A_m)^-1 B */
                for (i = 0; i < N; i++) {
                    double col = 0.0;
                    int l;
                    for (l = 0; l < N; l++) col -= inv[i * N + l] * REAL(B)[l * M + k];
                    g[j * M + k] += REAL(C_y)[j * N + i] * col;
                }
            }
        *INTERNAL(rcond_tracking) = fmin(*INTERNAL(rcond_tracking), linalg_inverse(M, g, n_gain));
        for (i = 0; i < N; i++)
            for (j = 0; j < M; j++) {
                INTERNAL(B_m)[i * M + j] = 0.0;
                for (k = 0; k < M; k++) INTERNAL(B_m)[i * M + j] += REAL(B)[i * M + k] * n_gain[k * M + j];
            }
    }
    if (!(*INTERNAL(rcond_tracking) >= RCOND_MIN)) {
        *INTERNAL(rcond_tracking) = 0.0;
        for (k = 0; k < N * M; k++) INTERNAL(M_x)[k] = INTERNAL(B_m)[k] = 0.0;
    }
}

/* tracking_mode 2: x_m <- Phi_m x_m + Gamma_m r over the step h, exact for r held (Phi_m, Gamma_m cached per h). */
static int advance_reference_model(ModelData *data, double h) {
    const int w = N + M;
    double aug[(N + M) * (N + M)], ex[(N + M) * (N + M)], next[N];
    int i, j, k;
    if (h != *INTERNAL(h_m)) {
        for (k = 0; k < w * w; k++) aug[k] = 0.0;
        for (i = 0; i < N; i++) {
            for (k = 0; k < N; k++) aug[i * w + k] = INTERNAL(A_m)[i * N + k] * h;
            for (j = 0; j < M; j++) aug[i * w + N + j] = INTERNAL(B_m)[i * M + j] * h;
        }
        if (linalg_expm(w, aug, ex)) return 1;
        for (i = 0; i < N; i++) {
            for (k = 0; k < N; k++) INTERNAL(Phi_m)[i * N + k] = ex[i * w + k];
            for (j = 0; j < M; j++) INTERNAL(Gamma_m)[i * M + j] = ex[i * w + N + j];
        }
        *INTERNAL(h_m) = h;
    }
    for (i = 0; i < N; i++) {
        next[i] = 0.0;
        for (k = 0; k < N; k++) next[i] += INTERNAL(Phi_m)[i * N + k] * INTERNAL(x_m)[k];
        for (j = 0; j < M; j++) next[i] += INTERNAL(Gamma_m)[i * M + j] * REAL(r)[j];
    }
    for (i = 0; i < N; i++) INTERNAL(x_m)[i] = next[i];
    return 0;
}

/* (4) s = C e */
static void sliding_function(const ModelData *data, const double x_ref[N], double s[M]) {
    int i, j;
    for (j = 0; j < M; j++) {
        s[j] = 0.0;
        for (i = 0; i < N; i++) s[j] += REAL(C)[j * N + i] * (REAL(x)[i] - x_ref[i]);
    }
}

void model_calculate_outputs(ModelData *data) {
    const double epsilon = *REAL(epsilon);
    const double *k_e = REAL(K_E), *cb = INTERNAL(CB), *cb_inv_c = INTERNAL(CB_inv_C);
    double e[N], tracking[N], s[M], law_eq[M] = {0.0}, law_sw[M] = {0.0}, x_ref[N], dx_ref[N];
    double x_dev[N], ref_dev[N];
    const int mode = data->integer[I_switching_mode];
    int i, j, k;
    tracking_reference(data, x_ref, dx_ref);
    for (i = 0; i < N; i++) { /* the law in the linear model's coordinates: deviations from the operating point */
        x_dev[i] = REAL(x)[i] - REAL(x_op)[i];
        ref_dev[i] = x_ref[i] - REAL(x_op)[i];
    }
    for (i = 0; i < N; i++) {
        e[i] = REAL(x)[i] - x_ref[i];
        tracking[i] = dx_ref[i]; /* dx_ref - A (x_ref - x_op) */
        for (k = 0; k < N; k++) tracking[i] -= REAL(A)[i * N + k] * ref_dev[k];
    }
    sliding_function(data, x_ref, s);
    if (mode >= 2) reaching_law(data, x_dev, ref_dev, dx_ref, s, law_eq, law_sw);
    for (j = 0; j < M; j++) {
        double phi = 0.0, u_eq = 0.0, gain = REAL(upsilon)[j], u_fuzzy = 0.0, direction, u_sw;
        for (k = 0; k < M; k++) phi += cb[k * M + j] * s[k]; /* (15) phi_j = s^T C b_j */
        /* (8)-(9) u_E = -K_E e, plus (CB)^-1 C (dx_ref - A x_ref) that keeps s' = 0 along the reference (7) */
        for (i = 0; i < N; i++) u_eq += -k_e[j * N + i] * e[i] + cb_inv_c[j * N + i] * tracking[i];
        if (mode == 0) { /* (14) with |e_i| for |x_i|; else (16): upsilon_j alone */
            for (i = 0; i < N; i++) gain += (REAL(delta)[i] + epsilon * fabs(k_e[j * N + i])) * fabs(e[i]);
            gain /= 1.0 - epsilon;
        }
        direction = REAL(phi_bl)[j] > 0 ? sat(phi / REAL(phi_bl)[j]) : sgn(phi);
        u_sw = -gain * direction;
        if (mode >= 2) u_sw = law_sw[j]; /* a reaching law instead of (14)/(16) */
        if (mode == 6) u_eq = law_eq[j]; /* the discrete law's own equivalent control */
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
    double *cb_inv = INTERNAL(CB_inv);
    double *cb = INTERNAL(CB), *cb_inv_c = INTERNAL(CB_inv_C), *k_e = REAL(K_E);
    int i, j, k;
    for (j = 0; j < M; j++)
        for (k = 0; k < M; k++) {
            cb[j * M + k] = 0.0;
            for (i = 0; i < N; i++) cb[j * M + k] += REAL(C)[j * N + i] * REAL(B)[i * M + k];
        }
    *INTERNAL(rcond_CB) = linalg_inverse(M, cb, cb_inv);
    if (data->integer[I_switching_mode] == 6) discrete_model(data);
    tracking_model(data);
    if (!(*INTERNAL(rcond_CB) >= RCOND_MIN)) {
        for (k = 0; k < M * N; k++) cb_inv_c[k] = k_e[k] = 0.0;
        for (k = 0; k < M * M; k++) cb_inv[k] = 0.0;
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

/* The discrete law's conditions (switching_mode 6): C Gamma invertible, 0 < q_j T_s < 1, eps_j > 0. */
static int validate_reaching_law(const ModelData *data, char msg[MODEL_MSG_LEN]) {
    const double T = *REAL(T_s);
    int j;
    if (data->integer[I_tracking_mode] != 0 && !(*INTERNAL(rcond_tracking) >= RCOND_MIN)) {
        snprintf(msg, MODEL_MSG_LEN, data->integer[I_tracking_mode] == 1 ?
                 "tracking_mode 1: [A B; C_y 0] is singular (no equilibrium x_ref for a reference r); check A, B, C_y" :
                 "tracking_mode 2: A_m = A - B K_m or its DC gain C_y (-A_m)^-1 B is singular; check K_m, C_y");
        return 1;
    }
    if (data->integer[I_switching_mode] != 6) return 0;
    if (!(*INTERNAL(rcond_CGamma) >= RCOND_MIN)) {
        snprintf(msg, MODEL_MSG_LEN, "C Gamma (Gamma = int_0^T_s e^(A t) dt B, T_s = %g) is singular, ill-conditioned "
                 "or not finite (reciprocal condition number %.3g < %g): the discrete reaching law does not exist", T,
                 *INTERNAL(rcond_CGamma), RCOND_MIN);
        return 1;
    }
    for (j = 0; j < M; j++) {
        if (!(REAL(q)[j] * T > 0.0 && REAL(q)[j] * T < 1.0)) {
            snprintf(msg, MODEL_MSG_LEN, "q[%d] T_s = %g: the discrete reaching law needs 0 < q_j T_s < 1", j + 1,
                     REAL(q)[j] * T);
            return 1;
        }
        if (!(REAL(eps)[j] > 0.0)) {
            snprintf(msg, MODEL_MSG_LEN, "eps[%d] = %g: the discrete reaching law needs eps_j > 0", j + 1, REAL(eps)[j]);
            return 1;
        }
    }
    return 0;
}

/* An operating point works with tracking_mode 0 only: modes 1 and 2 compute x_ref in the linear model's coordinates. */
static int validate_operating_point(const ModelData *data, char msg[MODEL_MSG_LEN]) {
    int i;
    if (data->integer[I_tracking_mode] == 0) return 0;
    for (i = 0; i < N + M; i++)
        if ((i < N ? REAL(x_op)[i] : REAL(u_op)[i - N]) != 0.0) {
            snprintf(msg, MODEL_MSG_LEN, "tracking_mode %d with a non-zero operating point (x_op, u_op) is not yet "
                     "supported; use tracking_mode 0", data->integer[I_tracking_mode]);
            return 1;
        }
    return 0;
}

int model_validate(const ModelData *data, char msg[MODEL_MSG_LEN]) {
    if (validate_operating_point(data, msg)) return 1;
    if (!(*INTERNAL(rcond_CB) >= RCOND_MIN)) {
        snprintf(msg, MODEL_MSG_LEN, "C B is singular or ill-conditioned (reciprocal condition number %.3g < %g): "
                 "(9) K_E = (CB)^-1 C A does not exist; check the parameters A, B, C", *INTERNAL(rcond_CB), RCOND_MIN);
        return 1;
    }
    return validate_reaching_law(data, msg);
}

int model_do_step(ModelData *data, double t, double h, char msg[MODEL_MSG_LEN]) {
    double s[M], x_ref[N], dx_ref[N];
    const int mode = data->integer[I_switching_mode];
    int j;
    (void)t;
    if (mode == 6 && !(fabs(h - *REAL(T_s)) <= 1e-9 * *REAL(T_s))) {
        snprintf(msg, MODEL_MSG_LEN, "communicationStepSize = %.17g is not the controller period T_s = %.17g of the "
                 "discrete reaching law (switching_mode 6)", h, *REAL(T_s));
        return 1;
    }
    tracking_reference(data, x_ref, dx_ref);
    sliding_function(data, x_ref, s); /* latch s for Delta s in (24) at the next sample */
    for (j = 0; j < M; j++) INTERNAL(s_prev)[j] = s[j];
    if (mode == 5) /* super-twisting: v_j <- v_j - h k2_j sw(s_j), explicit Euler over the step just taken */
        for (j = 0; j < M; j++) INTERNAL(v_st)[j] -= h * REAL(k2)[j] * reaching_direction(data, j, s[j]);
    if (data->integer[I_tracking_mode] == 2 && advance_reference_model(data, h)) {
        snprintf(msg, MODEL_MSG_LEN, "the reference model's matrix exponential over h = %g failed", h);
        return 1;
    }
    *INTERNAL(has_prev) = 1.0;
    return 0;
}
