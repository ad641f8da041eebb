/* Linear plant (1) of a design file, x' = A x + B u + w, with DIM_n states and DIM_m inputs.
 *
 * About an operating point (x_op, u_op) the model is one of deviations: the internal state is d = x - x_op,
 * d' = A d + B (u - u_op) + w, and the output is x = x_op + d (x_op = u_op = 0: the plain model).
 *
 * Over a communication step of length h with u and w held, the exact solution is
 *   x(t + h) = Phi x(t) + Gamma (B u + w),  Phi = e^(A h),  Gamma = integral_0^h e^(A tau) d tau,
 * both read off the exponential of the augmented matrix [[A, I], [0, 0]] h (Van Loan, IEEE Trans. Autom. Control
 * 23(3), 1978). They are cached for the last step size, so a fixed-step master pays for one exponential per run.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_glue.h"
#include "linalg.h"

#define N DIM_n
#define M DIM_m
#define REAL(name) (data->real + R_##name)
#define INTERNAL(name) (data->internal + S_##name)

typedef char sizes_fit[(M >= 1 && 2 * N <= LINALG_MAX) ? 1 : -1];

/* B (u - u_op) + w at the current inputs */
static void forcing(const ModelData *data, double f[N]) {
    int i, j;
    for (i = 0; i < N; i++) {
        f[i] = REAL(w)[i];
        for (j = 0; j < M; j++) f[i] += REAL(B)[i * M + j] * (REAL(u)[j] - REAL(u_op)[j]);
    }
}

void model_calculate_outputs(ModelData *data) {
    double f[N];
    int i, k;
    forcing(data, f);
    for (i = 0; i < N; i++) {
        double dx = f[i];
        for (k = 0; k < N; k++) dx += REAL(A)[i * N + k] * INTERNAL(state)[k];
        REAL(x)[i] = REAL(x_op)[i] + INTERNAL(state)[i];
        REAL(dx)[i] = dx; /* (1) with the nominal or perturbed A, B set as parameters */
    }
}

void model_initialize(ModelData *data) {
    int i;
    for (i = 0; i < N; i++) INTERNAL(state)[i] = REAL(x0)[i] - REAL(x_op)[i]; /* the deviation */
    *INTERNAL(h_cached) = 0.0; /* A may have changed: no cached transition matrices */
}

int model_validate(const ModelData *data, char msg[MODEL_MSG_LEN]) {
    (void)data;
    (void)msg;
    return 0; /* any finite A, B, x0 is a valid plant */
}

/* Phi and Gamma for step h from the exponential of [[A, I], [0, 0]] h (2N x 2N) */
static int transition(ModelData *data, double h, char msg[MODEL_MSG_LEN]) {
    double augmented[4 * N * N], exponential[4 * N * N];
    int i, k;
    memset(augmented, 0, sizeof augmented);
    for (i = 0; i < N; i++) {
        for (k = 0; k < N; k++) augmented[i * 2 * N + k] = REAL(A)[i * N + k] * h;
        augmented[i * 2 * N + N + i] = h;
    }
    if (linalg_expm(2 * N, augmented, exponential)) {
        snprintf(msg, MODEL_MSG_LEN, "the matrix exponential of A h (h = %g) is not finite", h);
        return 1;
    }
    for (i = 0; i < N; i++)
        for (k = 0; k < N; k++) {
            INTERNAL(Phi)[i * N + k] = exponential[i * 2 * N + k];
            INTERNAL(Gamma)[i * N + k] = exponential[i * 2 * N + N + k];
        }
    *INTERNAL(h_cached) = h;
    return 0;
}

int model_do_step(ModelData *data, double t, double h, char msg[MODEL_MSG_LEN]) {
    double f[N], next[N];
    int i, k;
    (void)t;
    if (h != *INTERNAL(h_cached) && transition(data, h, msg)) return 1;
    forcing(data, f);
    for (i = 0; i < N; i++) {
        next[i] = 0.0;
        for (k = 0; k < N; k++)
            next[i] += INTERNAL(Phi)[i * N + k] * INTERNAL(state)[k] + INTERNAL(Gamma)[i * N + k] * f[k];
    }
    for (i = 0; i < N; i++)
        if (!isfinite(next[i])) {
            snprintf(msg, MODEL_MSG_LEN, "x[%d] = %g is not finite after the step: the plant diverges", i + 1, next[i]);
            return 1;
        }
    memcpy(INTERNAL(state), next, sizeof next);
    return 0;
}
