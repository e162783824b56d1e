/*
 * hill_model: kneecosim.models.hill's ScalarHill in C, for the twins that use it
 * (EmgTorqueEstimatorC, WearerC): stiff-tendon Hill muscles of the knee, [AAN] eqs. (4)-(9) as
 * docs/physics.md §4 restates them, muscle order RF, VL, VM, VI, SM, ST, BL, BS.
 *
 * _compile (S_c-scaled quartics and their derivatives), ScalarHill.terms, torques and
 * activation_step (exact step of eq. 5): the same operations in the same order. The parameter
 * sets, geometries and limits come from models/ through the generated <block>_c_data.h, which
 * the block includes first.
 */
#ifndef HILL_MODEL_H
#define HILL_MODEL_H

#include "twin_pymath.h"

#define HILL_N 8

/* models.parameters.HillMuscleParams */
typedef struct {
    double l_o_m[HILL_N], l_s_t[HILL_N], F_max[HILL_N], S_c[HILL_N];
    double v_max_factor, B_m, gamma, tau_act, tau_deact;
} HillMuscleParams;

/* The muscle sets and geometries by name (fmus.emg_torque_estimator.MUSCLE_SETS, GEOMETRIES) */
static const char *const MUSCLE_SET_NAMES[N_MUSCLE_SETS] = MUSCLE_SET_NAMES_INIT;
static const HillMuscleParams MUSCLE_SETS[N_MUSCLE_SETS] = MUSCLE_SETS_INIT;
static const char *const GEOMETRY_NAMES[N_GEOMETRIES] = GEOMETRY_NAMES_INIT;
static const double GEOMETRY_COEFFS[N_GEOMETRIES][HILL_N][5] = GEOMETRY_COEFFS_INIT;

/* models.hill.ScalarHill (with models.hill._compile) */
typedef struct {
    double c[HILL_N][5], d[HILL_N][5];
    double l_s_t[HILL_N], inv_l_o_m[HILL_N], inv_v_max[HILL_N], f_max[HILL_N];
    double neg_inv_gamma, b_m, beta, inv_tau_act;
} ScalarHill;

/* ScalarHill.__init__: geometry quartics (KneeMuscleGeometry.coeffs, dcoeffs) scaled by S_c;
   the array arithmetic is numpy's (no exception), the scalar one Python's */
static inline void hill_init(ScalarHill *h, const HillMuscleParams *p, const double coeffs[][5]) {
    for (int j = 0; j < HILL_N; j++) {
        for (int i = 0; i < 5; i++) {
            double dcoeff = i < 4 ? coeffs[j][i + 1] * (double)(i + 1) : 0.0;
            h->c[j][i] = coeffs[j][i] * p->S_c[j];
            h->d[j][i] = dcoeff * p->S_c[j];
        }
        h->l_s_t[j] = p->l_s_t[j];
        h->inv_l_o_m[j] = 1.0 / p->l_o_m[j];
        h->inv_v_max[j] = 1.0 / (p->v_max_factor * p->l_o_m[j]);
        h->f_max[j] = p->F_max[j];
    }
    h->neg_inv_gamma = py_div(-1.0, p->gamma);
    h->b_m = p->B_m;
    h->beta = py_div(p->tau_act, p->tau_deact);
    h->inv_tau_act = py_div(1.0, p->tau_act);
}

/* ScalarHill.terms: active torque per unit activation of each muscle, and tau_hd */
static inline double hill_terms(const ScalarHill *h, double phi, double dphi,
                                double active[HILL_N]) {
    double p, tau_hd = 0.0;
    if (!(isfinite(phi) && isfinite(dphi))) {
        for (int j = 0; j < HILL_N; j++) active[j] = 0.0;
        return 0.0;
    }
    p = py_min(py_max(phi, PHI_GEOMETRY_MIN), PHI_GEOMETRY_MAX);
    for (int j = 0; j < HILL_N; j++) {
        const double *c = h->c[j], *d = h->d[j];
        double l_mt = c[0] + p * (c[1] + p * (c[2] + p * (c[3] + p * c[4])));
        double r = d[0] + p * (d[1] + p * (d[2] + p * d[3]));
        double lbar = (l_mt - h->l_s_t[j]) * h->inv_l_o_m[j];
        double v, f_v, x, fr;
        if (lbar < 0.0) lbar = 0.0;
        v = r * dphi * h->inv_v_max[j];
        if (v <= 0.0) {
            if (v < -VBAR_LIMIT) v = -VBAR_LIMIT;
            f_v = py_div(0.3 * (v + 1.0), 0.3 - v);
        } else {
            if (v > VBAR_LIMIT) v = VBAR_LIMIT;
            f_v = py_div(2.34 * v + 0.039, 1.3 * v + 0.039);
        }
        x = lbar - 1.0;
        fr = h->f_max[j] * r;
        tau_hd += fr * h->b_m * v;
        active[j] = fr * py_exp(x * x * h->neg_inv_gamma) * f_v;
    }
    return tau_hd;
}

/* ScalarHill.torques: (tau_h, tau_hd) for activations already in [0, 1] ([AAN] eq. 2) */
static inline double hill_torques(const ScalarHill *h, const double a[HILL_N], double phi,
                                  double dphi, double *tau_hd) {
    double active[HILL_N], total = 0.0;
    *tau_hd = hill_terms(h, phi, dphi, active);
    for (int j = 0; j < HILL_N; j++) total += a[j] * active[j];
    return total + *tau_hd;
}

/* ScalarHill.activation_step: exact eq. (5) step with c held, a and c in [0, 1] */
static inline void hill_activation_step(const ScalarHill *h, double a[HILL_N],
                                        const double c[HILL_N], double dt) {
    double beta = h->beta, k = -dt * h->inv_tau_act;
    for (int j = 0; j < HILL_N; j++) {
        double g = beta + (1.0 - beta) * c[j];
        double a_inf = py_div(c[j], g);
        a[j] = a_inf + (a[j] - a_inf) * py_exp(g * k);
    }
}

#endif
