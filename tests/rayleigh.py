"""An independent reference for the tests: the effective conductivity of the square array of
discs by Rayleigh's multipole method (as extended by Perrins, McKenzie & McPhedran 1979),
with no mesh at all.

Near the disc at the origin (radius a, conductivity s, matrix 1, unit cell, mean gradient
1 along x) the potential outside is Re sum_{n odd} (A_n z^n + B_n z^-n); continuity of u and
of the flux at |z| = a gives B_n = -beta a^(2n) A_n, beta = (s - 1) / (s + 1). The regular
part is the mean field plus the other discs' multipoles (Rayleigh's identity):

    A_n = delta_n1 - sum_{m odd} C(m + n - 1, n) S_(m + n) B_m,

with the lattice sums S_k = sum' (p + i q)^-k of the square lattice (Eisenstein series of the
Gaussian integers: S_4 = Gamma(1/4)^8 / (960 pi^2), the rest from the Weierstrass recurrence
with g3 = 0; S_k = 0 unless 4 | k) and S_2 = pi, the shape-dependent sum that the mean field
fixes. The mean flux is then 1 - 2 pi B_1: Rayleigh's formula
1 + 2 f / (T - f - 0.305827 f^4 / T - ...), T = 1 / beta, at the first truncation.
"""

from __future__ import annotations

from math import exp, gamma, lgamma, log, pi

import numpy as np


def lattice_sums(kmax: int) -> np.ndarray:
    """S_k for k = 0 .. kmax (S_2 = pi, the Rayleigh value)."""
    c = {1: 3.0 * gamma(0.25) ** 8 / (960.0 * pi ** 2), 2: 0.0}  # c_k = (2k + 1) S_(2k + 2)
    for k in range(3, kmax // 2):
        c[k] = 3.0 / ((2 * k + 3) * (k - 2)) * sum(c[m] * c[k - 1 - m] for m in range(1, k - 1))
    S = np.zeros(kmax + 1)
    for k, v in c.items():
        if 2 * k + 2 <= kmax:
            S[2 * k + 2] = v / (2 * k + 1)
    S[2] = pi
    return S


def square_array(fraction: float, contrast: float, multipoles: int = 80) -> float:
    """Effective conductivity of the square array of discs at area ``fraction`` and ``contrast``
    (converged to 1e-9 at f = 0.75 with the default 80 odd multipoles)."""
    a = np.sqrt(fraction / pi)
    beta = 1.0 if contrast == float("inf") else (contrast - 1.0) / (contrast + 1.0)
    if beta == 0.0:
        return 1.0
    ms = np.arange(1, 2 * multipoles, 2)
    S = lattice_sums(4 * multipoles + 2)
    M = np.zeros((multipoles, multipoles))
    for i, n in enumerate(ms):  # unknowns y_m = B_m / a^m; row n multiplied by a^n
        for j, m in enumerate(ms):
            k = m + n
            if S[k]:
                M[i, j] = S[k] * exp(lgamma(k) - lgamma(n + 1) - lgamma(m) + k * log(a))
    M -= np.eye(multipoles) / beta  # -y_n / beta + sum_m C S a^(m+n) y_m = a delta_n1
    rhs = np.zeros(multipoles)
    rhs[0] = a
    y = np.linalg.solve(M, rhs)
    return float(1.0 - 2.0 * pi * a * y[0])
