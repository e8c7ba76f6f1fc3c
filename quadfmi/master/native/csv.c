/* Rows of records as CSV text, each float in Python's repr (its shortest round trip) and each
 * Boolean as 1 / 0: what quadfmi/master/results.py's CsvWriter wrote value by value in Python
 * (~1 us a value), in C (Ryu's shortest digits, ryu/) and without Python's lock, so that a
 * writer thread formats while the step loop steps.
 *
 * Python's repr (PyOS_double_to_string, format 'r'): the shortest digits d1..dn that read back
 * as the value, with decimal exponent E (value = d1.d2..dn 10^E); written as
 * d1.d2..dn e+-XX (at least two exponent digits, no '.' when n = 1) when E < -4 or E >= 16,
 * else positionally with at least one digit after the point ("100.0", "0.001"); "nan", "inf",
 * "-inf", "0.0", "-0.0" as such. */
#include <math.h>
#include <string.h>

#include "ryu/ryu.h"

/* The longest text of one value: "-" + 17 digits + "." + "e-308" is 25; positional at most
 * "-0.0000" + 17 digits or "-" + 16 digits + ".0". */
#define MAX_VALUE_CHARS 26

static char *put_digits(char *p, const char *digits, int n) {
    memcpy(p, digits, (size_t)n);
    return p + n;
}

static char *put_exponential(char *p, const char *digits, int n, int e) {
    *p++ = digits[0];
    if (n > 1) {
        *p++ = '.';
        p = put_digits(p, digits + 1, n - 1);
    }
    *p++ = 'e';
    *p++ = e < 0 ? '-' : '+';
    if (e < 0) e = -e;
    if (e >= 100) *p++ = (char)('0' + e / 100);
    *p++ = (char)('0' + e / 10 % 10);
    *p++ = (char)('0' + e % 10);
    return p;
}

static char *put_positional(char *p, const char *digits, int n, int e) {
    const int point = e + 1;            /* digits before the decimal point */
    if (point <= 0) {
        memcpy(p, "0.", 2);
        p += 2;
        memset(p, '0', (size_t)-point);
        return put_digits(p - point, digits, n);
    }
    if (point < n) {
        p = put_digits(p, digits, point);
        *p++ = '.';
        return put_digits(p, digits + point, n - point);
    }
    p = put_digits(p, digits, n);
    memset(p, '0', (size_t)(point - n));
    p += point - n;
    memcpy(p, ".0", 2);
    return p + 2;
}

/* repr(v) at p; returns the end. */
static char *put_double(char *p, double v) {
    if (isnan(v)) {
        memcpy(p, "nan", 3);
        return p + 3;
    }
    if (signbit(v)) {
        *p++ = '-';
        v = -v;
    }
    if (isinf(v) || v == 0.0) {
        memcpy(p, isinf(v) ? "inf" : "0.0", 3);
        return p + 3;
    }
    char ryu[32], digits[17];
    const int length = d2s_buffered_n(v, ryu);     /* d[.ddd]E[-]x, x of 1 to 3 digits */
    int mark = length - 2;
    while (ryu[mark] != 'E') --mark;
    const int n = mark == 1 ? 1 : mark - 1;        /* digits: d, then those after the point */
    digits[0] = ryu[0];
    memcpy(digits + 1, ryu + 2, (size_t)(n - 1));
    const int negative = ryu[mark + 1] == '-';
    int e = 0;
    for (int i = mark + 1 + negative; i < length; ++i) e = 10 * e + (ryu[i] - '0');
    if (negative) e = -e;
    return e < -4 || e >= 16 ? put_exponential(p, digits, n, e) : put_positional(p, digits, n, e);
}

/* The most bytes quadfmi_csv_rows writes for n_rows rows of n_fields fields. */
long quadfmi_csv_capacity(long n_rows, long n_fields) {
    return n_rows * (n_fields * (MAX_VALUE_CHARS + 1) + 1);
}

/* n_rows rows of row_bytes bytes each from `rows`, field f at offset[f], a double or, where
 * boolean[f], one byte 0 / 1; one line of comma-separated text per row into `out` (room for
 * quadfmi_csv_capacity bytes). Returns the bytes written. */
long quadfmi_csv_rows(const unsigned char *rows, long n_rows, long row_bytes, long n_fields,
                      const long *offset, const unsigned char *boolean, char *out) {
    char *p = out;
    for (long r = 0; r < n_rows; ++r) {
        const unsigned char *row = rows + r * row_bytes;
        for (long f = 0; f < n_fields; ++f) {
            if (f) *p++ = ',';
            if (boolean[f]) {
                *p++ = row[offset[f]] ? '1' : '0';
            } else {
                double v;
                memcpy(&v, row + offset[f], sizeof v);
                p = put_double(p, v);
            }
        }
        *p++ = '\n';
    }
    return (long)(p - out);
}
