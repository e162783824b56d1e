/*
 * emg_model: kneecosim.models.emg's streaming EmgPipeline in C (EmgTorqueEstimatorC):
 * [AAN] section III, docs/physics.md §4. Raw EMG -> Butterworth high-pass -> full-wave
 * rectification -> Butterworth low-pass -> (env - rest) / (mvc - rest) clipped to [0, 1].
 *
 * _biquads (transposed direct form II, scipy's sosfilt recursion), envelope_sample and
 * process_sample, the same operations in the same order. The sections EMG_HP, EMG_LP are
 * models.emg.design_filters(), written by kneecosim.fmus.native_data at build time.
 */
#ifndef EMG_MODEL_H
#define EMG_MODEL_H

#include "twin_pymath.h"

#define EMG_MAX_CHANNELS 4

static const double EMG_HP[N_HP_SECTIONS][5] = EMG_HP_INIT;
static const double EMG_LP[N_LP_SECTIONS][5] = EMG_LP_INIT;

typedef struct {
    int n_channels;
    double inv_span[EMG_MAX_CHANNELS], rest[EMG_MAX_CHANNELS];
    double z_hp[N_HP_SECTIONS][EMG_MAX_CHANNELS][2];
    double z_lp[N_LP_SECTIONS][EMG_MAX_CHANNELS][2];
    long invalid_samples;
} EmgPipeline;

/* EmgPipeline.__init__ and reset (mvc, rest per channel) */
static inline void emg_init(EmgPipeline *e, int n_channels, const double *mvc, const double *rest) {
    memset(e, 0, sizeof *e);
    e->n_channels = n_channels;
    for (int ch = 0; ch < n_channels; ch++)
        if (mvc[ch] <= rest[ch]) twin_raise("ValueError", "mvc must exceed rest on every channel");
    for (int ch = 0; ch < n_channels; ch++) {
        e->inv_span[ch] = py_div(1.0, mvc[ch] - rest[ch]);
        e->rest[ch] = rest[ch];
    }
}

/* models.emg._biquads: one sample through cascaded sections, channel ch's state in place */
static inline double emg_biquads(double v, const double sections[][5], int n_sections,
                                 double z[][EMG_MAX_CHANNELS][2], int ch) {
    for (int s = 0; s < n_sections; s++) {
        double b0 = sections[s][0], b1 = sections[s][1], b2 = sections[s][2];
        double a1 = sections[s][3], a2 = sections[s][4];
        double *zs = z[s][ch];
        double y = b0 * v + zs[0];
        zs[0] = b1 * v - a1 * y + zs[1];
        zs[1] = b2 * v - a2 * y;
        v = y;
    }
    return v;
}

/* EmgPipeline.process_sample (with envelope_sample): raw sample per channel -> c in [0, 1] */
static inline void emg_process_sample(EmgPipeline *e, const double *x, double *c) {
    for (int ch = 0; ch < e->n_channels; ch++) {
        double v = x[ch], env, cc;
        if (!isfinite(v)) {
            e->invalid_samples += 1;
            v = 0.0;
        }
        v = fabs(emg_biquads(v, EMG_HP, N_HP_SECTIONS, e->z_hp, ch)); /* high-pass, rectify */
        env = emg_biquads(v, EMG_LP, N_LP_SECTIONS, e->z_lp, ch);      /* low-pass: envelope */
        cc = (env - e->rest[ch]) * e->inv_span[ch];
        c[ch] = cc < 0.0 ? 0.0 : (cc > 1.0 ? 1.0 : cc);
    }
}

#endif
