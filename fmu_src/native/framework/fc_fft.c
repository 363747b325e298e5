/* Complex DFT of any length: recursive mixed-radix Cooley-Tukey over the prime factors of n,
 * and Bluestein's chirp transform (through a power-of-two length) when n has a prime factor so
 * large that the O(n p) butterflies would be slow. */
#include "fc_fft.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define LARGEST_DIRECT_PRIME 1021u
#define TWO_PI 6.283185307179586476925286766559

typedef struct {
    size_t n;        /* full length: the twiddles are exp(sign 2 pi i j / n) */
    const double *wr, *wi;
    double *tr, *ti; /* scratch of the largest prime factor's length */
} plan;

static size_t smallest_factor(size_t n)
{
    size_t p;
    if (n % 2 == 0) return 2;
    for (p = 3; p * p <= n; p += 2)
        if (n % p == 0) return p;
    return n;
}

/* out[k * 1] (k < n) = DFT of in[j * stride] (j < n); `step` = full length / n for the twiddles. */
static void transform(const plan *pl, size_t n, size_t stride, size_t step, const double *ir, const double *ii,
                      double *outr, double *outi)
{
    size_t p, m, r, k, q;
    if (n == 1) {
        outr[0] = ir[0];
        outi[0] = ii[0];
        return;
    }
    p = smallest_factor(n);
    m = n / p;
    for (r = 0; r < p; r++)
        transform(pl, m, stride * p, step * p, ir + r * stride, ii + r * stride, outr + r * m, outi + r * m);
    for (k = 0; k < m; k++) {
        for (r = 0; r < p; r++) {
            pl->tr[r] = outr[r * m + k];
            pl->ti[r] = outi[r * m + k];
        }
        for (q = 0; q < p; q++) {
            const size_t kk = k + q * m;
            double sr = 0.0, si = 0.0;
            for (r = 0; r < p; r++) {
                /* w_n^(r kk) = W_N^(r kk step mod N) */
                const size_t j = (size_t)(((uint64_t)r * kk % n) * step);
                const double wr = pl->wr[j], wi = pl->wi[j];
                sr += pl->tr[r] * wr - pl->ti[r] * wi;
                si += pl->tr[r] * wi + pl->ti[r] * wr;
            }
            outr[kk] = sr;
            outi[kk] = si;
        }
    }
}

static size_t largest_factor(size_t n)
{
    size_t p, largest = 1;
    while (n > 1) {
        p = smallest_factor(n);
        largest = p;
        while (n % p == 0) n /= p;
    }
    return largest;
}

static int mixed_radix(size_t n, int sign, double *re, double *im)
{
    size_t j, p = largest_factor(n);
    double *mem = (double *)malloc((4 * n + 2 * p) * sizeof(double));
    double *wr, *wi, *outr, *outi;
    plan pl;
    if (!mem) return -1;
    wr = mem; wi = wr + n; outr = wi + n; outi = outr + n;
    for (j = 0; j < n; j++) {
        const double a = TWO_PI * (double)j / (double)n;
        wr[j] = cos(a);
        wi[j] = sign * sin(a);
    }
    pl.n = n; pl.wr = wr; pl.wi = wi; pl.tr = outi + n; pl.ti = pl.tr + p;
    transform(&pl, n, 1, 1, re, im, outr, outi);
    memcpy(re, outr, n * sizeof(double));
    memcpy(im, outi, n * sizeof(double));
    free(mem);
    return 0;
}

/* X_k = c_k sum_j (x_j c_j) conj(c)_(k-j), c_j = exp(sign i pi j^2 / n): a convolution of length m. */
static int bluestein(size_t n, int sign, double *re, double *im)
{
    size_t m = 1, j;
    double *mem, *ar, *ai, *br, *bi, *cr, *ci;
    while (m < 2 * n - 1) m *= 2;
    mem = (double *)malloc((4 * m + 2 * n) * sizeof(double));
    if (!mem) return -1;
    ar = mem; ai = ar + m; br = ai + m; bi = br + m; cr = bi + m; ci = cr + n;
    memset(mem, 0, 4 * m * sizeof(double));
    for (j = 0; j < n; j++) {
        /* j^2 mod 2n exactly, so the chirp's angle stays accurate for large j */
        const uint64_t q = ((uint64_t)j * (uint64_t)j) % (2u * (uint64_t)n);
        const double a = 3.14159265358979323846264338327950 * (double)q / (double)n;
        cr[j] = cos(a);
        ci[j] = sign * sin(a);
    }
    for (j = 0; j < n; j++) {
        ar[j] = re[j] * cr[j] - im[j] * ci[j];
        ai[j] = re[j] * ci[j] + im[j] * cr[j];
        br[j] = cr[j];
        bi[j] = -ci[j];
        if (j) {
            br[m - j] = cr[j];
            bi[m - j] = -ci[j];
        }
    }
    if (mixed_radix(m, -1, ar, ai) || mixed_radix(m, -1, br, bi)) {
        free(mem);
        return -1;
    }
    for (j = 0; j < m; j++) {
        const double xr = ar[j] * br[j] - ai[j] * bi[j], xi = ar[j] * bi[j] + ai[j] * br[j];
        ar[j] = xr;
        ai[j] = xi;
    }
    if (mixed_radix(m, 1, ar, ai)) {
        free(mem);
        return -1;
    }
    for (j = 0; j < n; j++) {
        const double xr = ar[j] / (double)m, xi = ai[j] / (double)m;
        re[j] = xr * cr[j] - xi * ci[j];
        im[j] = xr * ci[j] + xi * cr[j];
    }
    free(mem);
    return 0;
}

int fc_dft(size_t n, int sign, double *re, double *im)
{
    if (n <= 1) return 0;
    if (largest_factor(n) > LARGEST_DIRECT_PRIME) return bluestein(n, sign, re, im);
    return mixed_radix(n, sign, re, im);
}
