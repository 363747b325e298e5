/* Complex discrete Fourier transform of any length (mixed radix; Bluestein for large primes). */
#ifndef FC_FFT_H
#define FC_FFT_H

#include <stddef.h>

/* In place: x_j <- sum_k x_k exp(sign * 2 pi i j k / n), sign +1 or -1, unscaled; re and im
   hold n values each. Returns 0, or -1 if memory ran out. */
int fc_dft(size_t n, int sign, double *re, double *im);

#endif
