/*
 * numpy_random: numpy.random.default_rng(seed) in C, for WearerC's EMG noise.
 *
 * The bit generator is numpy's PCG64 (128-bit LCG, XSL-RR output) seeded as numpy seeds it:
 * SeedSequence(seed).generate_state(4, uint64) -> pcg64_set_seed. The Gaussian draws are numpy's
 * own random_standard_normal (its ziggurat), linked at build time from the libnpyrandom static
 * library numpy ships for C extensions (numpy/random/lib); nothing of numpy is copied here. The
 * same seed therefore gives the same numbers as the Python block, bit for bit.
 */
#ifndef NUMPY_RANDOM_H
#define NUMPY_RANDOM_H

#include <stdint.h>

#include "bitgen.h" /* numpy/_core/include/numpy/random/bitgen.h */
#include "twin_pymath.h"

double random_standard_normal(bitgen_t *bitgen_state); /* numpy's, from libnpyrandom */

typedef unsigned __int128 u128;

/* numpy.random.PCG64's state (its has_uint32 buffer is unused by standard_normal) */
typedef struct {
    u128 state, inc;
} Pcg64;

#define PCG64_MULTIPLIER (((u128)0x2360ED051FC65DA4ULL << 64) | (u128)0x4385DF649FCCF645ULL)

static inline void pcg64_step(Pcg64 *r) { r->state = r->state * PCG64_MULTIPLIER + r->inc; }

static inline uint64_t pcg64_next64(void *st) {
    Pcg64 *r = (Pcg64 *)st;
    uint64_t x;
    unsigned rot;
    pcg64_step(r);
    x = (uint64_t)(r->state >> 64) ^ (uint64_t)r->state; /* XSL-RR */
    rot = (unsigned)(r->state >> 122);
    return (x >> rot) | (x << ((64u - rot) & 63u));
}

static inline uint32_t pcg64_next32(void *st) { return (uint32_t)pcg64_next64(st); }

static inline double pcg64_next_double(void *st) {
    return (double)(pcg64_next64(st) >> 11) * (1.0 / 9007199254740992.0);
}

/* numpy.random.SeedSequence's hash mixing (uint32 arithmetic) */
#define SS_INIT_A 0x43b0d7e5u
#define SS_MULT_A 0x931e8875u
#define SS_INIT_B 0x8b51f9ddu
#define SS_MULT_B 0x58f38dedu
#define SS_MIX_MULT_L 0xca01f9ddu
#define SS_MIX_MULT_R 0x4973f715u
#define SS_XSHIFT 16
#define SS_POOL 4

static inline uint32_t ss_hashmix(uint32_t value, uint32_t *hash_const) {
    value ^= *hash_const;
    *hash_const *= SS_MULT_A;
    value *= *hash_const;
    value ^= value >> SS_XSHIFT;
    return value;
}

static inline uint32_t ss_mix(uint32_t x, uint32_t y) {
    uint32_t result = SS_MIX_MULT_L * x - SS_MIX_MULT_R * y;
    result ^= result >> SS_XSHIFT;
    return result;
}

/* default_rng(seed) for 0 <= seed < 2**32: SeedSequence(seed) (entropy [seed], pool of 4,
   no spawn key), generate_state(4, uint64), pcg64_set_seed(state words 0-1, inc words 2-3) */
static inline void pcg64_seed(Pcg64 *r, long long seed) {
    uint32_t pool[SS_POOL], hash_const = SS_INIT_A, words[8], hb = SS_INIT_B;
    uint64_t w64[4];
    u128 initstate, initseq;
    if (seed < 0) twin_raise("ValueError", "expected non-negative integer");
    if (seed > 0xffffffffLL) twin_raise("ValueError", "seed above 2**32 is not supported");
    for (int i = 0; i < SS_POOL; i++) /* mix_entropy */
        pool[i] = ss_hashmix(i == 0 ? (uint32_t)seed : 0u, &hash_const);
    for (int src = 0; src < SS_POOL; src++)
        for (int dst = 0; dst < SS_POOL; dst++)
            if (src != dst) pool[dst] = ss_mix(pool[dst], ss_hashmix(pool[src], &hash_const));
    for (int i = 0; i < 8; i++) { /* generate_state: 8 uint32 words, cycling the pool */
        uint32_t v = pool[i % SS_POOL];
        v ^= hb;
        hb *= SS_MULT_B;
        v *= hb;
        v ^= v >> SS_XSHIFT;
        words[i] = v;
    }
    for (int k = 0; k < 4; k++) w64[k] = (uint64_t)words[2 * k] | ((uint64_t)words[2 * k + 1] << 32);
    initstate = ((u128)w64[0] << 64) | w64[1];
    initseq = ((u128)w64[2] << 64) | w64[3];
    r->state = 0; /* pcg_setseq_128_srandom_r */
    r->inc = (initseq << 1) | 1u;
    pcg64_step(r);
    r->state += initstate;
    pcg64_step(r);
}

/* Generator.standard_normal(size): n draws in C order */
static inline void standard_normal_fill(Pcg64 *r, double *out, long n) {
    bitgen_t bg;
    bg.state = r;
    bg.next_uint64 = pcg64_next64;
    bg.next_uint32 = pcg64_next32;
    bg.next_double = pcg64_next_double;
    bg.next_raw = pcg64_next64;
    for (long i = 0; i < n; i++) out[i] = random_standard_normal(&bg);
}

#endif
