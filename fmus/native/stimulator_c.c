/*
 * StimulatorC: the open-loop stimulator (kneecosim.fmus.stimulator, [FES] Fig. 4) in C.
 *
 * A recruitment schedule (alpha_before until t_on, alpha_after from t_on until t_off) turned
 * into a pulse width by the inverse recruitment curve, and the recruitment that pulse width
 * gives back: kneecosim.models.demar._logistic, recruitment, pulse_width_for (docs/physics.md §2,
 * chosen shape), the same operations in the same order.
 */
#include "stimulator_c_vars.h"

typedef struct {
    int unused;
} Internal;

#include "twin_fmi2.h"

/* StimulationParams as the recruitment curve reads it */
typedef struct {
    double pw_max, pw_threshold, pw_half, pw_slope;
} Stim;

/* kneecosim.models.demar._logistic */
static double logistic(double pw, const Stim *stim) {
    return py_div(1.0, 1.0 + py_exp(py_div(-(pw - stim->pw_half), stim->pw_slope)));
}

/* kneecosim.models.demar.recruitment: alpha in [0, 1] for pulse width pw (docs/physics.md §2) */
static double recruitment(double pw, const Stim *stim) {
    double s_lo, s_hi, alpha;
    if (!(pw > stim->pw_threshold)) return 0.0; /* also catches NaN */
    if (pw >= stim->pw_max) return 1.0;
    s_lo = logistic(stim->pw_threshold, stim);
    s_hi = logistic(stim->pw_max, stim);
    alpha = py_div(logistic(pw, stim) - s_lo, s_hi - s_lo);
    return py_min(1.0, py_max(0.0, alpha));
}

/* kneecosim.models.demar.pulse_width_for: exact inverse of recruitment */
static double pulse_width_for(double alpha, const Stim *stim) {
    double s_lo, s_hi, s, pw;
    if (!(alpha > 0.0)) return 0.0; /* also catches NaN */
    if (alpha >= 1.0) return stim->pw_max;
    s_lo = logistic(stim->pw_threshold, stim);
    s_hi = logistic(stim->pw_max, stim);
    s = s_lo + alpha * (s_hi - s_lo);
    pw = stim->pw_half + stim->pw_slope * py_log(py_div(s, 1.0 - s));
    return py_min(stim->pw_max, py_max(stim->pw_threshold, pw));
}

static Stim stim_of(Instance *c) {
    Stim s;
    s.pw_max = R(pw_max);
    s.pw_threshold = R(pw_threshold);
    s.pw_half = R(pw_half);
    s.pw_slope = R(pw_slope);
    return s;
}

/* Stimulator.setup: nothing to check (StimulationParams takes any values) */
static void block_setup(Instance *c) { (void)c; }

/* Stimulator._publish */
static void publish(Instance *c, double t) {
    Stim stim = stim_of(c);
    double level = (R(t_on) <= t && t < R(t_off)) ? R(alpha_after) : R(alpha_before);
    R(pulse_width) = pulse_width_for(level, &stim);
    R(alpha) = recruitment(R(pulse_width), &stim);
}

static void block_initial_outputs(Instance *c) { publish(c, 0.0); }

static void block_advance(Instance *c, double t, double h) { publish(c, t + h); }
