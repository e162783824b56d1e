/*
 * twin_pymath: Python's float semantics for the native twins (fmus/native/<block>_c.c).
 *
 * A twin computes the same bits as its models/ module because it does the same IEEE double
 * operations in the same order (no FMA contraction, see CFLAGS in fmus/native_fmu.py) and calls
 * the same libm functions CPython's math module calls. Where Python raises instead of returning
 * inf or NaN (a division by zero, math.exp overflowing, math.log of a negative number), these
 * helpers raise too: twin_raise() unwinds to the FMI entry point, which logs the same
 * "ExceptionType: message" the Python FMU logs and returns fmi2Error. So the twin refuses the
 * same parameters, with the same reason, as the Python block.
 */
#ifndef TWIN_PYMATH_H
#define TWIN_PYMATH_H

#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* math.pi (M_PI is not in strict C99) */
#define PY_PI 3.141592653589793

/* libm through pointers the compiler cannot see through: CPython calls these functions, so the
   twin must too (gcc would turn pow(x, 2.0) into x*x, which glibc's pow does not always equal,
   or a sin and a cos of one angle into one sincos). */
typedef double (*libm1)(double);
typedef double (*libm2)(double, double);
static libm1 volatile libm_exp = exp, libm_log = log, libm_sin = sin, libm_cos = cos;
static libm1 volatile libm_tanh = tanh, libm_atan = atan, libm_log1p = log1p;
static libm2 volatile libm_pow = pow, libm_atan2 = atan2;

/* The innermost entry point that catches a twin_raise (per thread: instances may step in
   parallel threads) and the "Type: message" it raised. */
static __thread jmp_buf *twin_catch;
static __thread char twin_why[1024];

static inline void twin_raise(const char *type, const char *fmt, ...) {
    va_list ap;
    int n = snprintf(twin_why, sizeof twin_why, "%s: ", type);
    va_start(ap, fmt);
    vsnprintf(twin_why + n, sizeof twin_why - (size_t)n, fmt, ap);
    va_end(ap);
    if (twin_catch == NULL) abort(); /* a raise outside an entry point: a bug of the twin */
    longjmp(*twin_catch, 1);
}

/* repr(float): the shortest digits that round-trip, in Python's fixed or exponent layout. */
static inline void py_repr(double x, char *out, size_t size) {
    char digits[64];
    int prec, exp10;
    if (isnan(x)) {
        snprintf(out, size, "nan");
        return;
    }
    if (isinf(x)) {
        snprintf(out, size, x > 0 ? "inf" : "-inf");
        return;
    }
    if (x == 0.0) {
        snprintf(out, size, signbit(x) ? "-0.0" : "0.0");
        return;
    }
    for (prec = 0; prec < 17; prec++) {
        snprintf(digits, sizeof digits, "%.*e", prec, x);
        if (strtod(digits, NULL) == x) break;
    }
    snprintf(digits, sizeof digits, "%.*e", prec, x);
    exp10 = atoi(strchr(digits, 'e') + 1);
    if (exp10 < -4 || exp10 >= 16) {
        /* mantissa without trailing zeros, exponent with sign and at least two digits */
        char *e = strchr(digits, 'e');
        *e = '\0';
        snprintf(out, size, "%.24se%c%02d", digits, exp10 < 0 ? '-' : '+', abs(exp10));
    } else {
        int decimals = prec - exp10;
        snprintf(out, size, "%.*f", decimals > 0 ? decimals : 0, x);
        if (decimals <= 0) strncat(out, ".0", size - strlen(out) - 1);
    }
}

static inline double py_div(double a, double b) {
    if (b == 0.0) twin_raise("ZeroDivisionError", "float division by zero");
    return a / b;
}

static inline double py_exp(double x) {
    double r = libm_exp(x);
    if (isinf(r) && isfinite(x)) twin_raise("OverflowError", "math range error");
    return r;
}

static inline double py_log(double x) {
    if (x <= 0.0) twin_raise("ValueError", "math domain error");
    return libm_log(x);
}

static inline double py_sqrt(double x) {
    if (x < 0.0) twin_raise("ValueError", "math domain error");
    return sqrt(x);
}

static inline double py_sin(double x) {
    if (isinf(x)) twin_raise("ValueError", "math domain error");
    return libm_sin(x);
}

static inline double py_cos(double x) {
    if (isinf(x)) twin_raise("ValueError", "math domain error");
    return libm_cos(x);
}

/* x ** y for floats */
static inline double py_pow(double x, double y) {
    double r;
    if (x == 0.0 && y < 0.0)
        twin_raise("ZeroDivisionError", "0.0 cannot be raised to a negative power");
    r = libm_pow(x, y);
    if (isinf(r) && isfinite(x) && isfinite(y))
        twin_raise("OverflowError", "(34, 'Numerical result out of range')");
    return r;
}

static inline void py_integral_check(double x) {
    if (isnan(x)) twin_raise("ValueError", "cannot convert float NaN to integer");
    if (isinf(x)) twin_raise("OverflowError", "cannot convert float infinity to integer");
}

/* math.floor / math.ceil: an integer (held in a double, exact below 2**53) */
static inline double py_floor(double x) {
    py_integral_check(x);
    return floor(x);
}

static inline double py_ceil(double x) {
    py_integral_check(x);
    return ceil(x);
}

/* Python's max(a, b) / min(a, b): the first argument unless the second is strictly
   greater / smaller (so a NaN second argument loses, a NaN first one wins). */
static inline double py_max(double a, double b) { return (b > a) ? b : a; }
static inline double py_min(double a, double b) { return (b < a) ? b : a; }

/* float(text) for the words of a parameter string: decimal, inf, nan (no hex floats). */
static inline double py_float(const char *word) {
    char *end;
    double value;
    const char *p;
    for (p = word; *p; p++)
        if (*p == 'x' || *p == 'X') break;
    value = strtod(word, &end);
    if (*word == '\0' || *end != '\0' || *p != '\0')
        twin_raise("ValueError", "could not convert string to float: '%s'", word);
    return value;
}

#endif
