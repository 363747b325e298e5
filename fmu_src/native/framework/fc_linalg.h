/* Small dense linear algebra on row-major double arrays (no allocation in the hot paths). */
#ifndef FC_LINALG_H
#define FC_LINALG_H

/* y = M x, M of rows x cols */
void fc_matvec(int rows, int cols, const double *M, const double *x, double *y);
/* y += M x */
void fc_matvec_add(int rows, int cols, const double *M, const double *x, double *y);
/* E = exp(M) for M of n x n (scaling and squaring with a diagonal Pade approximant);
   returns 0, or -1 if memory ran out or M is not finite. */
int fc_expm(int n, const double *M, double *E);

#endif
