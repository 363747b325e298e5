/* Small dense linear algebra: matrix-vector products and the matrix exponential. */
#include "fc_linalg.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void fc_matvec(int rows, int cols, const double *M, const double *x, double *y)
{
    int i;
    for (i = 0; i < rows; i++) y[i] = 0.0;
    fc_matvec_add(rows, cols, M, x, y);
}

void fc_matvec_add(int rows, int cols, const double *M, const double *x, double *y)
{
    int i, j;
    for (i = 0; i < rows; i++) {
        double s = 0.0;
        const double *row = M + (size_t)i * (size_t)cols;
        for (j = 0; j < cols; j++) s += row[j] * x[j];
        y[i] += s;
    }
}

static void matmul(int n, const double *A, const double *B, double *C)
{
    int i, j, k;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) C[i * n + j] = 0.0;
        for (k = 0; k < n; k++) {
            const double a = A[i * n + k];
            if (a == 0.0) continue;
            for (j = 0; j < n; j++) C[i * n + j] += a * B[k * n + j];
        }
    }
}

/* Solve D X = N in place (N becomes X) by LU with partial pivoting; -1 if D is singular. */
static int solve(int n, double *D, double *N)
{
    int i, j, k;
    for (k = 0; k < n; k++) {
        int p = k;
        double best = fabs(D[k * n + k]);
        for (i = k + 1; i < n; i++)
            if (fabs(D[i * n + k]) > best) best = fabs(D[i * n + k]), p = i;
        if (best == 0.0) return -1;
        if (p != k) {
            for (j = 0; j < n; j++) {
                double t = D[k * n + j]; D[k * n + j] = D[p * n + j]; D[p * n + j] = t;
                t = N[k * n + j]; N[k * n + j] = N[p * n + j]; N[p * n + j] = t;
            }
        }
        for (i = k + 1; i < n; i++) {
            const double f = D[i * n + k] / D[k * n + k];
            if (f == 0.0) continue;
            for (j = k; j < n; j++) D[i * n + j] -= f * D[k * n + j];
            for (j = 0; j < n; j++) N[i * n + j] -= f * N[k * n + j];
        }
    }
    for (k = n - 1; k >= 0; k--) {
        for (j = 0; j < n; j++) {
            double s = N[k * n + j];
            for (i = k + 1; i < n; i++) s -= D[k * n + i] * N[i * n + j];
            N[k * n + j] = s / D[k * n + k];
        }
    }
    return 0;
}

int fc_expm(int n, const double *M, double *E)
{
    /* Pade (8, 8) on M / 2^s with ||M / 2^s||_inf <= 1/2: truncation far below double precision */
    enum { Q = 8 };
    size_t nn = (size_t)n * (size_t)n;
    double *A = (double *)malloc(4 * nn * sizeof(double));
    double *P, *N, *D;
    double norm = 0.0, c = 1.0, scale;
    int i, j, k, s = 0;
    if (!A) return -1;
    P = A + nn; N = P + nn; D = N + nn;
    for (i = 0; i < n; i++) {
        double row = 0.0;
        for (j = 0; j < n; j++) row += fabs(M[i * n + j]);
        if (row > norm) norm = row;
    }
    if (!isfinite(norm)) {
        free(A);
        return -1;
    }
    if (norm > 0.5) s = (int)ceil(log2(norm / 0.5));
    scale = ldexp(1.0, -s);
    for (i = 0; i < (int)nn; i++) A[i] = M[i] * scale;
    /* N = sum c_k A^k, D = sum (-1)^k c_k A^k, P the running power */
    memset(N, 0, nn * sizeof(double));
    memset(D, 0, nn * sizeof(double));
    for (i = 0; i < n; i++) N[i * n + i] = D[i * n + i] = 1.0;
    memcpy(P, A, nn * sizeof(double));
    for (k = 1; k <= Q; k++) {
        c *= (double)(Q - k + 1) / (double)(k * (2 * Q - k + 1));
        for (i = 0; i < (int)nn; i++) {
            N[i] += c * P[i];
            D[i] += (k % 2 ? -c : c) * P[i];
        }
        if (k < Q) {
            matmul(n, P, A, E);
            memcpy(P, E, nn * sizeof(double));
        }
    }
    if (solve(n, D, N) != 0) {
        free(A);
        return -1;
    }
    for (k = 0; k < s; k++) {
        matmul(n, N, N, E);
        memcpy(N, E, nn * sizeof(double));
    }
    memcpy(E, N, nn * sizeof(double));
    free(A);
    return 0;
}
