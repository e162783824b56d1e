/*
 * demar_model: kneecosim.models.demar in C, for the twins that use it (StimulatorC,
 * DemarQuadricepsC, FesControllerC): docs/physics.md §2, [FES] eqs. (1), (4), (8), (10).
 *
 * Function by function the Python module: quadriceps_length, rest_length, recruitment,
 * pulse_width_for, chemical_control, full_model_rhs, and DemarMuscle's stepping (full model with
 * the pulse train, simplified model). Same operations in the same order; Python's exceptions
 * through twin_pymath.h.
 */
#ifndef DEMAR_MODEL_H
#define DEMAR_MODEL_H

#include "twin_pymath.h"

/* Two event times closer than this (s) are the same instant (models.demar.EVENT_TOLERANCE). */
#define EVENT_TOLERANCE 1e-9
/* RK4 substep bound of DemarMuscle.step (s) (models.demar.MAX_SUBSTEP). */
#define DEMAR_MAX_SUBSTEP 0.5e-3
/* Inputs are clipped to these (models.demar.PHI_INPUT_RANGE, DPHI_INPUT_LIMIT). */
#define PHI_INPUT_LOW (-PY_PI)
#define PHI_INPUT_HIGH (2.0 * PY_PI)
#define DPHI_INPUT_LIMIT 100.0

/* models.parameters.StimulationParams */
typedef struct {
    double frequency, current, pw_max, pw_threshold, pw_half, pw_slope;
} StimulationParams;

/* models.parameters.QuadricepsGeometry */
typedef struct {
    double L0, r_p, L_iq, b_l;
} QuadricepsGeometry;

/* models.parameters.DemarParams (L_m0 = None: the rest length L_q(pi/2)) */
typedef struct {
    double Ks, Lc0, Ls0, u_ch, Fm, Km, U_c, U_r, T_c, Fm_full, Km_full;
} DemarParams;

/* models.demar.quadriceps_length: L_q(phi), [FES] eq. (1) */
static inline double quadriceps_length(double phi, const QuadricepsGeometry *geom) {
    return py_sqrt(py_pow(geom->L0, 2.0) - py_pow(geom->r_p, 2.0)) + geom->r_p * phi +
           py_sqrt(py_pow(geom->L_iq, 2.0) - py_pow(geom->r_p, 2.0));
}

/* models.demar.rest_length: L_q0 = L_q(pi/2) */
static inline double rest_length(const QuadricepsGeometry *geom) {
    return quadriceps_length(PY_PI / 2.0, geom);
}

/* models.demar._logistic */
static inline double demar_logistic(double pw, const StimulationParams *stim) {
    return py_div(1.0, 1.0 + py_exp(py_div(-(pw - stim->pw_half), stim->pw_slope)));
}

/* models.demar.recruitment: alpha in [0, 1] for pulse width pw (s) (chosen shape) */
static inline double recruitment(double pw, const StimulationParams *stim) {
    double s_lo, s_hi, alpha;
    if (!(pw > stim->pw_threshold)) return 0.0; /* also catches NaN */
    if (pw >= stim->pw_max) return 1.0;
    s_lo = demar_logistic(stim->pw_threshold, stim);
    s_hi = demar_logistic(stim->pw_max, stim);
    alpha = py_div(demar_logistic(pw, stim) - s_lo, s_hi - s_lo);
    return py_min(1.0, py_max(0.0, alpha));
}

/* models.demar.pulse_width_for: exact inverse of recruitment */
static inline double pulse_width_for(double alpha, const StimulationParams *stim) {
    double s_lo, s_hi, s, pw;
    if (!(alpha > 0.0)) return 0.0; /* also catches NaN */
    if (alpha >= 1.0) return stim->pw_max;
    s_lo = demar_logistic(stim->pw_threshold, stim);
    s_hi = demar_logistic(stim->pw_max, stim);
    s = s_lo + alpha * (s_hi - s_lo);
    pw = stim->pw_half + stim->pw_slope * py_log(py_div(s, 1.0 - s));
    return py_min(stim->pw_max, py_max(stim->pw_threshold, pw));
}

/* models.demar.chemical_control: +U_c during T_c after each pulse at t = k/frequency, else
   -U_r (right-continuous) */
static inline double chemical_control(double t, const DemarParams *demar,
                                      const StimulationParams *stim) {
    double period = py_div(1.0, stim->frequency);
    double k = py_floor((t + EVENT_TOLERANCE) * stim->frequency);
    double phase = t - k * period;
    return phase < demar->T_c - EVENT_TOLERANCE ? demar->U_c : -demar->U_r;
}

/* models.demar.full_model_rhs: (Kc', Fc') of the full DEMAR model, [FES] eq. (4) */
static inline void full_model_rhs(double Kc, double Fc, double alpha_F, double u_ch,
                                  double E_dot, const DemarParams *demar, double L_m0,
                                  double *dKc, double *dFc) {
    double p = py_div(1.0, demar->Ks);
    double q = py_div(1.0, demar->Lc0 * demar->Ks);
    double a = py_div(L_m0, demar->Lc0);
    double b = L_m0;
    double s_u, s0, n_u, s_v, D;
    if (u_ch > 0.0) {
        s_u = 1.0;
        s0 = 1.0;
    } else {
        s_u = -1.0;
        s0 = 0.0;
    }
    n_u = (s0 * alpha_F * demar->Fm_full - s_u * Fc) * u_ch;
    s_v = (a * E_dot - q * n_u > 0.0) ? 1.0 : -1.0;
    D = 1.0 + p * Kc - s_v * q * Fc;
    if (D < 1e-3) D = 1e-3; /* unreachable for physical states; keeps the RHS finite */
    *dFc = py_div(n_u + (b * Kc - s_v * a * Fc) * E_dot, D);
    *dKc = (s0 * alpha_F * demar->Km_full - s_u * Kc) * u_ch + py_div(s_v * q * Kc * n_u, D) -
           py_div(s_v * a * Kc * E_dot, D);
}

/* ---- models.demar.DemarMuscle ------------------------------------------------------------ */
typedef struct {
    int simplified; /* model: 0 "full", 1 "simplified" */
    DemarParams demar;
    QuadricepsGeometry geom;
    StimulationParams stim;
    double L_m0, L_q0, period;
    /* state (DemarMuscle.get_state) */
    double Kc, Fc, alpha, t;
    double last_pulse; /* index k of the last pulse sampled (an integer) */
} DemarMuscle;

/* DemarMuscle.__init__ (after the model name was checked) */
static inline void demar_init(DemarMuscle *m, int simplified, const DemarParams *demar,
                              const QuadricepsGeometry *geom, const StimulationParams *stim) {
    m->simplified = simplified;
    m->demar = *demar;
    m->geom = *geom;
    m->stim = *stim;
    m->L_m0 = rest_length(geom); /* muscle_rest_length with L_m0 None */
    m->L_q0 = rest_length(geom);
    m->period = py_div(1.0, stim->frequency);
}

/* DemarMuscle.reset */
static inline void demar_reset(DemarMuscle *m, double Kc, double Fc) {
    m->Kc = Kc;
    m->Fc = Fc;
    m->alpha = 0.0;
    m->last_pulse = -1.0;
    m->t = 0.0;
}

/* DemarMuscle.u_ch: the chemical control at the time reached by the last step */
static inline double demar_u_ch(const DemarMuscle *m) {
    if (m->simplified) return m->demar.u_ch;
    return chemical_control(m->t, &m->demar, &m->stim);
}

/* DemarMuscle._force_length_fast: [FES] eq. (10), L_q linear in phi */
static inline double demar_force_length_fast(const DemarMuscle *m, double phi) {
    double rel = py_div(py_div(m->geom.r_p * (phi - PY_PI / 2.0), m->L_q0), m->geom.b_l);
    return py_exp(-rel * rel);
}

/* n = max(1, ceil(span / MAX_SUBSTEP - 1e-9)) */
static inline double demar_substeps(double span) {
    double n = py_ceil(span / DEMAR_MAX_SUBSTEP - 1e-9);
    return n < 1.0 ? 1.0 : n;
}

/* DemarMuscle._step_simplified: [FES] eq. (8) rows 1-2, RK4 on the linear system */
static inline void demar_step_simplified(DemarMuscle *m, double h, double alpha, double f_l,
                                         double dphi) {
    const DemarParams *d = &m->demar;
    double a1, a2, a4, m11, m21, m22, c1, c2, n, s, Kc, Fc;
    m->alpha = alpha;
    a1 = -d->u_ch;
    a2 = py_div(m->geom.r_p, d->Lc0);
    a4 = m->geom.r_p;
    m11 = a1 + a2 * dphi;
    m21 = a4 * dphi;
    m22 = a1 + a2 * dphi;
    c1 = d->u_ch * d->Km * alpha * f_l;
    c2 = d->u_ch * d->Fm * alpha * f_l;
    n = demar_substeps(h);
    s = h / n;
    Kc = m->Kc;
    Fc = m->Fc;
    for (double i = 0.0; i < n; i += 1.0) {
        double k1a = m11 * Kc + c1;
        double k1b = m21 * Kc + m22 * Fc + c2;
        double xa = Kc + 0.5 * s * k1a, xb = Fc + 0.5 * s * k1b;
        double k2a = m11 * xa + c1;
        double k2b = m21 * xa + m22 * xb + c2;
        double k3a, k3b, k4a, k4b;
        xa = Kc + 0.5 * s * k2a;
        xb = Fc + 0.5 * s * k2b;
        k3a = m11 * xa + c1;
        k3b = m21 * xa + m22 * xb + c2;
        xa = Kc + s * k3a;
        xb = Fc + s * k3b;
        k4a = m11 * xa + c1;
        k4b = m21 * xa + m22 * xb + c2;
        Kc += s / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a);
        Fc += s / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b);
    }
    m->Kc = Kc;
    m->Fc = Fc;
}

/* DemarMuscle._rk4_full */
static inline void demar_rk4_full(const DemarMuscle *m, double *Kc_io, double *Fc_io,
                                  double alpha_F, double u, double E_dot, double span) {
    const DemarParams *d = &m->demar;
    double L_m0 = m->L_m0, n = demar_substeps(span), s = span / n;
    double Kc = *Kc_io, Fc = *Fc_io;
    for (double i = 0.0; i < n; i += 1.0) {
        double k1a, k1b, k2a, k2b, k3a, k3b, k4a, k4b;
        full_model_rhs(Kc, Fc, alpha_F, u, E_dot, d, L_m0, &k1a, &k1b);
        full_model_rhs(Kc + 0.5 * s * k1a, Fc + 0.5 * s * k1b, alpha_F, u, E_dot, d, L_m0, &k2a,
                       &k2b);
        full_model_rhs(Kc + 0.5 * s * k2a, Fc + 0.5 * s * k2b, alpha_F, u, E_dot, d, L_m0, &k3a,
                       &k3b);
        full_model_rhs(Kc + s * k3a, Fc + s * k3b, alpha_F, u, E_dot, d, L_m0, &k4a, &k4b);
        Kc += s / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a);
        Fc += s / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b);
    }
    *Kc_io = Kc;
    *Fc_io = Fc;
}

/* Python's tuple order of the breakpoints (time, pulse index or -1) */
static inline int cut_before(double ta, double ka, double tb, double kb) {
    return ta < tb || (ta == tb && ka < kb);
}

/* DemarMuscle._step_full: [FES] eq. (4) over [t, t+h], split at the pulse instants k/f (alpha
   sampled there) and the ends of contraction k/f + T_c. The Python code collects and sorts the
   breakpoints; here the two sequences (each increasing) are merged in the same tuple order. */
static inline void demar_step_full(DemarMuscle *m, double t, double h, double pulse_width,
                                   double f_l, double dphi) {
    const DemarParams *d = &m->demar;
    double f = m->stim.frequency, period = m->period, eps = EVENT_TOLERANCE;
    double t_end = t + h;
    double E_dot = py_div(m->geom.r_p * dphi, m->L_m0);
    double alpha_new = recruitment(pulse_width, &m->stim);
    double k0 = py_floor((t + eps) * f), k_end = k0;
    double kp_next, kc_next, Kc = m->Kc, Fc = m->Fc, alpha = m->alpha, t0 = t;
    int last = 0;
    while (!(k_end * period >= t_end - eps)) k_end += 1.0; /* the loop's last k + 1 */
    kp_next = k0; /* next pulse candidate: tp >= t - eps */
    kc_next = k0; /* next contraction-end candidate: t + eps < tc < t_end - eps */
    for (;;) {
        double tb, kp;
        while (kp_next < k_end && !(kp_next * period >= t - eps)) kp_next += 1.0;
        while (kc_next < k_end) {
            double tc = kc_next * period + d->T_c;
            if (t + eps < tc && tc < t_end - eps) break;
            kc_next += 1.0;
        }
        if (kp_next < k_end &&
            (kc_next >= k_end ||
             cut_before(kp_next * period, kp_next, kc_next * period + d->T_c, -1.0))) {
            tb = kp_next * period;
            kp = kp_next;
            kp_next += 1.0;
        } else if (kc_next < k_end) {
            tb = kc_next * period + d->T_c;
            kp = -1.0;
            kc_next += 1.0;
        } else {
            tb = t_end; /* the final (t_end, -1) */
            kp = -1.0;
            last = 1;
        }
        if (tb - t0 > eps) {
            double u = chemical_control(0.5 * (t0 + tb), d, &m->stim);
            demar_rk4_full(m, &Kc, &Fc, alpha * f_l, u, E_dot, tb - t0);
            t0 = tb;
        }
        if (kp > m->last_pulse) { /* a pulse: recruit from the (held) pulse width */
            alpha = alpha_new;
            m->last_pulse = kp;
        }
        if (last) break;
    }
    m->Kc = Kc;
    m->Fc = Fc;
    m->alpha = alpha;
}

/* DemarMuscle.step: advance over [t, t+h] with the inputs held; non-finite inputs replaced,
   phi and dphi clipped */
static inline void demar_step(DemarMuscle *m, double t, double h, double pulse_width, double phi,
                              double dphi) {
    double f_l;
    if (!(h > 0.0 && isfinite(h) && isfinite(t))) return;
    if (!isfinite(pulse_width)) pulse_width = 0.0;
    if (!isfinite(phi)) phi = PY_PI / 2.0;
    if (!isfinite(dphi)) dphi = 0.0;
    phi = py_min(PHI_INPUT_HIGH, py_max(PHI_INPUT_LOW, phi));
    dphi = py_min(DPHI_INPUT_LIMIT, py_max(-DPHI_INPUT_LIMIT, dphi));
    f_l = demar_force_length_fast(m, phi);
    if (m->simplified)
        demar_step_simplified(m, h, recruitment(pulse_width, &m->stim), f_l, dphi);
    else
        demar_step_full(m, t, h, pulse_width, f_l, dphi);
    m->t = t + h;
    if (!(isfinite(m->Kc) && isfinite(m->Fc))) { /* defensive, unreachable */
        m->Kc = 0.0;
        m->Fc = 0.0;
    }
}

#endif
