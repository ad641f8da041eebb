/* Hydraulic axis physics: servo valve, cylinder, friction and load of one excavator axis.
 *
 * The nonlinear model whose linearisation is (29)-(30) of Ha, Nguyen, Rye, Durrant-Whyte, IEEE Trans. Ind. Electron.
 * 48(1), 2001 (double-rod cylinder at mid-stroke, chamber pressures summing to P_s):
 *
 *   M dv/dt                 = A_p p_L - B_v v - F_c tanh(v/v_s) - G x - F_ext      friction model below (30)
 *   (A_p L / (4 beta)) dp_L/dt = Q_L - A_p v - C_ip p_L                            (30) with V_t = A_p L
 *   Q_L = C_d K_v u sqrt(max(P_s - sign(u) p_L, 0) / rho)                          b of (30)
 *
 * Below a pressure drop dp_t (1e5 Pa by default, 0.5% of P_s) across the metering edge, sqrt(dp) is replaced by the
 * C1 polynomial dp (3 - dp/dp_t) / (2 sqrt(dp_t)), which meets sqrt at dp_t with the same slope and goes to zero with
 * a finite slope: flow at small pressure drops is laminar, and an infinite slope at dp = 0 would make the pressure
 * equation infinitely stiff when the piston rests on an end stop with the valve open. Above dp_t (every state of
 * the paper's scenarios) the law is exactly (30).
 *
 * The paper writes sgn(dx1/dt) inside b; the orifice physics uses the spool direction sign(u). They agree whenever
 * the piston moves in the direction the valve drives it.
 *
 * Model Exchange (the same FMU, FMI 2.0 and 3.0): the states x, v, p_L; their derivatives are derivatives() below,
 * the function the Co-Simulation integrator calls. The end stops are the discrete state `contact` (-1, 0, +1) with
 * two event indicators (z_lower, z_upper): while the piston is free, x and L - x (a landing: Event Mode puts the
 * piston on the stop at rest); while it rests on a stop, the net force at rest, signed so that it crosses zero when
 * the force starts pulling the piston off the stop (a release). The spool stage is Co-Simulation only: its stop at
 * +-1 would need two more indicators and states the ideal valve does not have, so valve_wn > 0 is refused on
 * leaving initialization of a Model Exchange instance.
 *
 * Optional servo-valve stage (valve_wn > 0): the orifice opens with the normalised spool position x_s instead of u,
 *
 *   d2x_s/dt2 = valve_wn^2 (u / valve_u_rated - x_s) - 2 valve_zeta valve_wn dx_s/dt,   |x_s| <= 1
 *   Q_L = C_d K_v valve_u_rated x_s sqrt(max(P_s - sign(x_s) p_L, 0) / rho)
 *
 * the second-order approximation of a servo valve's spool loop (W. J. Thayer, "Transfer Functions for Moog
 * Servovalves", Moog Technical Bulletin 103; H. E. Merritt, "Hydraulic Control Systems", 1967). The spool starts
 * centred and at rest; it stops inelastically at +-1 (the valve's range) and stays there while the command pushes it
 * outwards. With valve_wn = 0 the spool is ideal (x_s = u / valve_u_rated) and the model is the one without the stage,
 * operation for operation.
 *
 * u and F_ext are held over each communication step. States x, v, p_L (and x_s, dx_s/dt with the valve stage) are
 * integrated by an adaptive embedded Runge-Kutta 5(4) pair (Dormand-Prince) whose substep size is carried over between
 * steps; the error norm is the RMS over all the states. End stops at 0 and L are inelastic: a substep that crosses a
 * stop ends with the piston at the stop and at rest, and the piston stays there while the net force pushes it into
 * the stop.
 */
#include <math.h>
#include <stdio.h>

#include "fmu_glue.h"

#define R(name) (data->real[R_##name])

/* Local error control of the integrator: weight_i = ATOL_i + RTOL * |y_i|. The v and p_L tolerances are set by
 * what their errors do to x over a 1 ms step (dx ~ dv h, dx ~ A_p/M dp h^2/2): with these, x stays within about
 * 1e-10 m of a 1e-13-tolerance solution on a +-0.16 V input alternating every 1 ms (the worst case of the sampled
 * loop: the velocity crosses the friction knee at every step), and within 1e-11 m on smooth inputs. */
#define RTOL 1e-9
static const double ATOL[3] = {1e-12 /* x [m] */, 3e-9 /* v [m/s] */, 1e-1 /* p_L [Pa] */};
/* The spool's absolute tolerances: 1e-9 of the full opening, and 1e-9 full openings per 1/valve_wn */
#define ATOL_SPOOL 1e-9
#define N_STATES_MAX 5
/* Offsets of the end-stop event indicators (Model Exchange): 1e-12 m (the integrator's absolute tolerance on x)
 * and 1e-9 N (a release 1e-16 s late at the pressure's rate of rise on a stop): they keep an indicator off zero
 * where an importer could not see it change sign. */
#define Z_X 1e-12
#define Z_F 1e-9
#ifndef MAX_SUBSTEPS /* work limit of one communication step; the fuzz build lowers it to keep each input fast */
#define MAX_SUBSTEPS 100000000L
#endif

typedef struct {
    double area, damping, coulomb, stiffness, mass, leakage, stroke, v_scale;
    double inv_mass, inv_v_scale; /* 1/M and 1/v_s: the derivative multiplies instead of dividing */
    double k_pressure; /* 4 beta / (A_p L) */
    double q_gain;     /* C_d K_v u / sqrt(rho), the orifice flow per sqrt(Pa) */
    double supply, u_sign, f_ext;
    double dp_t, sqrt_dp_t; /* orifice transition pressure drop and its square root */
    int n;                  /* integrated states: 3 (ideal valve) or 5 (with the spool stage) */
    double atol[N_STATES_MAX];
    double q_spool;         /* C_d K_v valve_u_rated / sqrt(rho), the orifice flow per sqrt(Pa) at x_s = 1 */
    double wn2, damping2, spool_command; /* valve_wn^2, 2 valve_zeta valve_wn, u / valve_u_rated */
} Coefficients;

static Coefficients coefficients(const ModelData *data) {
    Coefficients k;
    k.area = R(A_p);
    k.damping = R(B_v);
    k.coulomb = R(F_c);
    k.stiffness = R(G);
    k.mass = R(M);
    k.leakage = R(C_ip);
    k.stroke = R(L);
    k.v_scale = R(v_s);
    k.inv_mass = 1.0 / R(M);
    k.inv_v_scale = 1.0 / R(v_s);
    k.k_pressure = 4.0 * R(beta) / (R(A_p) * R(L));
    k.q_gain = R(C_d) * R(K_v) * R(u) / sqrt(R(rho));
    k.supply = R(P_s);
    k.u_sign = (R(u) > 0) - (R(u) < 0);
    k.f_ext = R(F_ext);
    k.dp_t = R(dp_t);
    k.sqrt_dp_t = sqrt(R(dp_t));
    k.n = R(valve_wn) > 0.0 ? 5 : 3;
    k.atol[0] = ATOL[0];
    k.atol[1] = ATOL[1];
    k.atol[2] = ATOL[2];
    k.atol[3] = ATOL_SPOOL;
    k.atol[4] = ATOL_SPOOL * fmax(R(valve_wn), 1.0);
    k.q_spool = R(C_d) * R(K_v) * R(valve_u_rated) / sqrt(R(rho));
    k.wn2 = R(valve_wn) * R(valve_wn);
    k.damping2 = 2.0 * R(valve_zeta) * R(valve_wn);
    k.spool_command = R(u) / R(valve_u_rated);
    return k;
}

/* tanh(z) = (1 - e^(-2|z|)) / (1 + e^(-2|z|)) with the sign of z, from one exp: within 2.3e-16 of libm's tanh
 * (absolute; tanh is bounded by 1), and exactly +-1 for |z| > 19.1, where tanh(z) rounds to +-1. In the
 * chattering worst case the velocity stays inside the friction knee, where libm's tanh took about a quarter of the
 * step's time; this form costs about half as much. */
static double smooth_sign(double z) {
    const double magnitude = fabs(z);
    double decay;
    if (magnitude > 19.1) return z > 0.0 ? 1.0 : -1.0;
    decay = exp(-2.0 * magnitude);
    return copysign((1.0 - decay) / (1.0 + decay), z);
}

/* Net force on the piston; the friction term last, so that the terms before it need not wait for the exp. */
static double net_force(const Coefficients *k, double x, double v, double p) {
    return k->area * p - k->damping * v - k->stiffness * x - k->f_ext - k->coulomb * smooth_sign(v * k->inv_v_scale);
}

/* -1 resting on the lower stop, +1 on the upper stop, 0 free. */
static int contact_state(const Coefficients *k, double x, double v, double p) {
    if (x <= 0.0 && v <= 0.0 && net_force(k, x, 0.0, p) <= 0.0) return -1;
    if (x >= k->stroke && v >= 0.0 && net_force(k, x, 0.0, p) >= 0.0) return 1;
    return 0;
}

/* sqrt(max(dp, 0)), with the laminar C1 transition below dp_t described at the top of this file. */
static double orifice_root(const Coefficients *k, double dp) {
    if (dp >= k->dp_t) return sqrt(dp);
    if (dp <= 0.0) return 0.0;
    return dp * (3.0 - dp / k->dp_t) / (2.0 * k->sqrt_dp_t);
}

/* -1 resting on the lower spool stop, +1 on the upper one, 0 free (spool stage only). */
static int spool_contact_state(const Coefficients *k, double x_s, double v_s) {
    if (k->n == 3) return 0;
    if (x_s <= -1.0 && v_s <= 0.0 && k->spool_command <= -1.0) return -1;
    if (x_s >= 1.0 && v_s >= 0.0 && k->spool_command >= 1.0) return 1;
    return 0;
}

/* dy/dt for y = (x, v, p_L) or, with the spool stage, (x, v, p_L, x_s, dx_s/dt). contact and spool_contact are the
 * piston's and the spool's end-stop states. */
static void derivatives(const Coefficients *k, int contact, int spool_contact, const double y[], double dy[]) {
    const double v = contact ? 0.0 : y[1];
    double flow; /* Q_L */
    if (k->n == 3) {
        flow = k->q_gain * orifice_root(k, k->supply - k->u_sign * y[2]);
    } else {
        const double spool_sign = (y[3] > 0) - (y[3] < 0);
        flow = k->q_spool * y[3] * orifice_root(k, k->supply - spool_sign * y[2]);
        dy[3] = spool_contact ? 0.0 : y[4];
        dy[4] = spool_contact ? 0.0 : k->wn2 * (k->spool_command - y[3]) - k->damping2 * y[4];
    }
    dy[0] = v;
    dy[1] = contact ? 0.0 : net_force(k, y[0], v, y[2]) * k->inv_mass;
    dy[2] = k->k_pressure * (flow - k->area * v - k->leakage * y[2]);
}

/* One Dormand-Prince 5(4) trial step from y with derivative k1; writes the 5th-order result and returns the square
 * of the scaled RMS error estimate (<= 1 means accept; HUGE_VAL if not finite). k7 receives f(y_new)
 * (first-same-as-last). */
static double dopri_step(const Coefficients *k, int contact, int spool_contact, const double y[], const double k1[],
                         double h, double y_new[], double k7[]) {
    double k2[N_STATES_MAX], k3[N_STATES_MAX], k4[N_STATES_MAX], k5[N_STATES_MAX], k6[N_STATES_MAX],
        tmp[N_STATES_MAX], err = 0.0;
    const int n = k->n;
    int i;
    for (i = 0; i < n; i++) tmp[i] = y[i] + h * (k1[i] / 5.0);
    derivatives(k, contact, spool_contact, tmp, k2);
    for (i = 0; i < n; i++) tmp[i] = y[i] + h * (3.0 / 40.0 * k1[i] + 9.0 / 40.0 * k2[i]);
    derivatives(k, contact, spool_contact, tmp, k3);
    for (i = 0; i < n; i++) tmp[i] = y[i] + h * (44.0 / 45.0 * k1[i] - 56.0 / 15.0 * k2[i] + 32.0 / 9.0 * k3[i]);
    derivatives(k, contact, spool_contact, tmp, k4);
    for (i = 0; i < n; i++)
        tmp[i] = y[i] + h * (19372.0 / 6561.0 * k1[i] - 25360.0 / 2187.0 * k2[i] + 64448.0 / 6561.0 * k3[i] -
                             212.0 / 729.0 * k4[i]);
    derivatives(k, contact, spool_contact, tmp, k5);
    for (i = 0; i < n; i++)
        tmp[i] = y[i] + h * (9017.0 / 3168.0 * k1[i] - 355.0 / 33.0 * k2[i] + 46732.0 / 5247.0 * k3[i] +
                             49.0 / 176.0 * k4[i] - 5103.0 / 18656.0 * k5[i]);
    derivatives(k, contact, spool_contact, tmp, k6);
    for (i = 0; i < n; i++)
        y_new[i] = y[i] + h * (35.0 / 384.0 * k1[i] + 500.0 / 1113.0 * k3[i] + 125.0 / 192.0 * k4[i] -
                               2187.0 / 6784.0 * k5[i] + 11.0 / 84.0 * k6[i]);
    derivatives(k, contact, spool_contact, y_new, k7);
    for (i = 0; i < n; i++) {
        const double e = h * (71.0 / 57600.0 * k1[i] - 71.0 / 16695.0 * k3[i] + 71.0 / 1920.0 * k4[i] -
                              17253.0 / 339200.0 * k5[i] + 22.0 / 525.0 * k6[i] - 1.0 / 40.0 * k7[i]);
        const double scale = k->atol[i] + RTOL * fmax(fabs(y[i]), fabs(y_new[i]));
        err += (e / scale) * (e / scale);
    }
    err /= (double)n;
    return isfinite(err) ? err : HUGE_VAL;
}

void model_initialize(ModelData *data) {
    /* start at rest at x0 with the pressure that balances the static load: p_L(0) = (G x0 + F_ext(0)) / A_p */
    R(x) = fmin(fmax(R(x0), 0.0), R(L));
    R(v) = 0.0;
    R(p_L) = (R(G) * R(x) + R(F_ext)) / R(A_p);
    /* the valve stage starts centred (closed) and at rest */
    R(x_spool) = R(valve_wn) > 0.0 ? 0.0 : R(u) / R(valve_u_rated);
    data->internal[S_spool_v] = 0.0;
    {
        const Coefficients k = coefficients(data);
        data->internal[S_contact] = contact_state(&k, R(x), R(v), R(p_L));
    }
}

/* The piston's end-stop state of the last communication point or event (-1, 0, +1). */
static int stored_contact(const ModelData *data) {
    const double c = data->internal[S_contact];
    return c < 0.0 ? -1 : c > 0.0 ? 1 : 0;
}

/* The state vector (x, v, p_L) of the ideal valve; the spool stage never reaches Model Exchange. */
static void state_vector(const ModelData *data, double y[3]) {
    y[0] = R(x);
    y[1] = R(v);
    y[2] = R(p_L);
}

void model_derivatives(const ModelData *data, double dy[]) {
    const Coefficients k = coefficients(data);
    double y[3];
    state_vector(data, y);
    derivatives(&k, stored_contact(data), 0, y, dy);
}

int model_check_model_exchange(const ModelData *data, char msg[MODEL_MSG_LEN]) {
    if (R(valve_wn) > 0.0) {
        snprintf(msg, MODEL_MSG_LEN, "valve_wn = %.17g: the spool stage is Co-Simulation only (Model Exchange has "
                 "the states x, v, p_L of the ideal valve, valve_wn = 0)", R(valve_wn));
        return 1;
    }
    return 0;
}

/* Event Mode: a piston past a stop lands on it at rest (inelastic, as in model_do_step); then the contact state of
 * the (possibly reset) state, which releases a piston whose net force now pulls it off its stop. */
void model_event_update(ModelData *data, int *states_changed) {
    const Coefficients k = coefficients(data);
    *states_changed = 0;
    if (stored_contact(data) == 0 && (R(x) < 0.0 || R(x) > k.stroke)) {
        R(x) = R(x) < 0.0 ? 0.0 : k.stroke;
        R(v) = 0.0;
        *states_changed = 1;
    }
    data->internal[S_contact] = contact_state(&k, R(x), R(v), R(p_L));
    if (stored_contact(data) != 0 && R(v) != 0.0) {
        R(v) = 0.0;
        *states_changed = 1;
    }
}

void model_calculate_outputs(ModelData *data) {
    const Coefficients k = coefficients(data);
    const int contact = stored_contact(data);
    double y[N_STATES_MAX];
    R(a) = contact ? 0.0 : net_force(&k, R(x), R(v), R(p_L)) / k.mass;
    if (k.n == 3) R(x_spool) = k.spool_command; /* ideal valve: the spool is where u puts it */
    y[0] = R(x);
    y[1] = R(v);
    y[2] = R(p_L);
    y[3] = R(x_spool); /* the spool's opening (used only when valve_wn > 0) */
    /* (30): dp_L/dt, the pressure row of derivatives(), the same operations (the force row, which costs an exp,
     * is a's; derivatives() itself is not called here, to keep the communication step's cost) */
    {
        const double spool_sign = (y[3] > 0) - (y[3] < 0);
        const double flow = k.n == 3 ? k.q_gain * orifice_root(&k, k.supply - k.u_sign * y[2])
                                     : k.q_spool * y[3] * orifice_root(&k, k.supply - spool_sign * y[2]);
        R(dp_L) = k.k_pressure * (flow - k.area * (contact ? 0.0 : y[1]) - k.leakage * y[2]);
    }
    /* the end stops' event indicators: positive while nothing happens, an event when one turns <= 0 (FMI's
     * domains z > 0 and z <= 0). Free: the distance to the stop (+ Z_X, so that it is strictly positive on the
     * stop right after a release); on a stop: the net force at rest away from it (- Z_F, so that it is strictly
     * negative at rest with the force exactly balanced, and the release is the crossing into z > 0). */
    R(z_lower) = contact == -1 ? net_force(&k, R(x), 0.0, R(p_L)) - Z_F : R(x) + Z_X;
    R(z_upper) = contact == 1 ? -net_force(&k, R(x), 0.0, R(p_L)) - Z_F : k.stroke - R(x) + Z_X;
}

int model_validate(const ModelData *data, char msg[MODEL_MSG_LEN]) {
    if (R(x0) > R(L)) {
        snprintf(msg, MODEL_MSG_LEN, "x0 = %.17g is outside the stroke [0, L = %.17g]", R(x0), R(L));
        return 1;
    }
    if (!(R(x) >= 0.0 && R(x) <= R(L))) { /* a restored state must keep the piston within the stroke */
        snprintf(msg, MODEL_MSG_LEN, "x = %.17g is outside the stroke [0, L = %.17g]", R(x), R(L));
        return 1;
    }
    if (!(data->internal[S_contact] == -1.0 || data->internal[S_contact] == 0.0 ||
          data->internal[S_contact] == 1.0)) { /* a restored end-stop state */
        snprintf(msg, MODEL_MSG_LEN, "the end-stop state %.17g is not -1, 0 or 1", data->internal[S_contact]);
        return 1;
    }
    if (R(valve_wn) > 0.0 && !(fabs(R(x_spool)) <= 1.0)) { /* a restored spool must be within the valve's range */
        snprintf(msg, MODEL_MSG_LEN, "x_spool = %.17g is outside the valve's range [-1, 1]", R(x_spool));
        return 1;
    }
    return 0;
}

int model_do_step(ModelData *data, double t, double h, char msg[MODEL_MSG_LEN]) {
    const Coefficients k = coefficients(data);
    const double t_end = t + h, h_min = 1e-14 * fmax(1.0, fabs(t_end));
    double y[N_STATES_MAX], y_new[N_STATES_MAX], k1[N_STATES_MAX], k7[N_STATES_MAX];
    double time = t, h_sub = fmin(fmax(data->internal[S_h_sub], 1e-9), h);
    const double log_err_floor = log(1e-4);
    double log_err_accepted = log_err_floor; /* ln of the error of the last accepted substep (PI control) */
    long substeps = 0;
    int contact, spool_contact = 0, i;
    y[0] = R(x);
    y[1] = R(v);
    y[2] = R(p_L);
    if (k.n == 5) {
        y[3] = R(x_spool);
        y[4] = data->internal[S_spool_v];
        spool_contact = spool_contact_state(&k, y[3], y[4]);
        if (spool_contact) y[4] = 0.0;
    }
    contact = contact_state(&k, y[0], y[1], y[2]);
    if (contact) y[1] = 0.0;
    derivatives(&k, contact, spool_contact, y, k1);
    while (time < t_end) {
        const double remaining = t_end - time;
        const double h_try = remaining <= 1.01 * h_sub ? remaining : h_sub;
        const double err_squared = dopri_step(&k, contact, spool_contact, y, k1, h_try, y_new, k7);
        const double log_err = 0.5 * log(fmax(err_squared, 1e-20)); /* ln of the error, floored at 1e-10 */
        /* PI step-size control of DOPRI5 (Hairer, Norsett, Wanner, Solving ODEs I, II.4): factor 0.9 err^-0.17
         * err_accepted^0.04, as one exp of logarithms; growth at most 10x, shrinking at most 5x per trial */
        const double factor = err_squared > 1.0
                                  ? 0.9 / fmin(5.0, exp(0.17 * log_err))
                                  : fmin(10.0, fmax(0.2, 0.9 * exp(0.04 * log_err_accepted - 0.17 * log_err)));
        if (++substeps > MAX_SUBSTEPS) {
            snprintf(msg, MODEL_MSG_LEN, "more than %ld integrator substeps in one step of %g s", MAX_SUBSTEPS, h);
            return 1;
        }
        if (err_squared > 1.0) {
            h_sub = h_try * factor;
            if (h_sub < h_min) {
                snprintf(msg, MODEL_MSG_LEN, "integrator step size underflow (%g s) at x = %g, v = %g, p_L = %g",
                         h_sub, y[0], y[1], y[2]);
                return 1;
            }
            continue;
        }
        log_err_accepted = fmax(log_err, log_err_floor);
        time = h_try == remaining ? t_end : time + h_try;
        for (i = 0; i < k.n; i++) y[i] = y_new[i];
        if (h_try < remaining || factor < 1.0) h_sub = h_try * factor; /* keep the proposal across a short last step */
        {
            const int stopped = !contact && (y[0] < 0.0 || y[0] > k.stroke);
            const int spool_stopped = k.n == 5 && !spool_contact && (y[3] < -1.0 || y[3] > 1.0);
            int next, spool_next;
            if (stopped) { /* inelastic end stop */
                y[0] = y[0] < 0.0 ? 0.0 : k.stroke;
                y[1] = 0.0;
            }
            if (spool_stopped) { /* the spool at the end of the valve's range */
                y[3] = y[3] < 0.0 ? -1.0 : 1.0;
                y[4] = 0.0;
            }
            next = contact_state(&k, y[0], y[1], y[2]);
            spool_next = k.n == 5 ? spool_contact_state(&k, y[3], y[4]) : 0;
            if (stopped || next != contact || next != 0 || spool_stopped || spool_next != spool_contact ||
                spool_next != 0) {
                contact = next;
                spool_contact = spool_next;
                if (contact) y[1] = 0.0;
                if (spool_contact) y[4] = 0.0;
                derivatives(&k, contact, spool_contact, y, k1);
            } else {
                for (i = 0; i < k.n; i++) k1[i] = k7[i];
            }
        }
    }
    if (!(isfinite(y[0]) && isfinite(y[1]) && isfinite(y[2]))) {
        snprintf(msg, MODEL_MSG_LEN, "non-finite state x = %g, v = %g, p_L = %g", y[0], y[1], y[2]);
        return 1;
    }
    if (k.n == 5 && !(isfinite(y[3]) && isfinite(y[4]))) {
        snprintf(msg, MODEL_MSG_LEN, "non-finite spool state x_spool = %g, dx_spool/dt = %g", y[3], y[4]);
        return 1;
    }
    R(x) = y[0];
    R(v) = y[1];
    R(p_L) = y[2];
    data->internal[S_contact] = contact; /* the contact of the final state: contact_state(y) */
    if (k.n == 5) {
        R(x_spool) = y[3];
        data->internal[S_spool_v] = y[4];
    }
    data->internal[S_h_sub] = h_sub;
    return 0;
}
