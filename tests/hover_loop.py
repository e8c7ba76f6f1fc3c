"""An independent model of the sampled closed loop at hover, for checking quadfmi.analysis.

Written by hand from the paper (no code shared with ``quadfmi/analysis``): at hover with psi = 0
the linearised plant (3) and tracking law (8)-(12) split into channels.

* x (and, mirrored, y): states ``(x, vx, theta, q)``; ``x'' = -g theta`` (NED, ``Ub = m g``),
  ``q' = My / Jyy``. Eq. (8) linearised gives the desired acceleration
  ``-(kx1 e1 + kx2 e2)`` with ``kx1 = a1 alpha``, ``kx2 = (a1 + a2) beta``, hence (eq. 10)
  ``theta_d = (kx1 x + kx2 vx) / g``, and along the plant ``theta_d' = (kx1 vx - kx2 g theta) / g``,
  ``theta_d'' = -kx1 theta - kx2 q``; eqs. (11)-(12) at hover:
  ``My / Jyy = theta_d'' - d1 (theta - theta_d) - d2 (q - theta_d')``.
* z: states ``(z, vz)``, ``z'' = -dUb / m``, eq. (9): ``dUb = m (kz1 z + kz2 vz)`` with
  ``kz1 = c1 rho``, ``kz2 = (c1 + c2) eta``.
* psi: states ``(psi, r)``, ``Mz / Jzz = -d1 psi - d2 r``.

The controller holds its output over a step (zero-order hold), so one step maps
``x_k -> (Ad + Bd K) x_k`` with ``[Ad Bd] = expm([[A, B], [0, 0]] h)`` (scipy).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize

#: The paper's gains and constants (section V): a_i = b_i = c_i = 1, alpha = beta = gamma =
#: delta = eta = 1, rho = 2, D1 = D2 = diag(5, 5, 5), g = 9.81.
G = 9.81
KX1, KX2 = 1.0 * 1.0, (1.0 + 1.0) * 1.0
KZ1, KZ2 = 1.0 * 2.0, (1.0 + 1.0) * 1.0
D1 = D2 = 5.0


def channels() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(A, B, K)`` of the x, z and psi channels (y has the x channel's matrices)."""
    tilt = (np.array([[0, 1, 0, 0], [0, 0, -G, 0], [0, 0, 0, 1], [0, 0, 0, 0]], float),
            np.array([[0], [0], [0], [1.0]]),
            np.array([[D1 * KX1 / G, (D1 * KX2 + D2 * KX1) / G, -KX1 - D1 - D2 * KX2, -KX2 - D2]]))
    double_integrator, unit_input = np.array([[0, 1], [0, 0]], float), np.array([[0], [1.0]])
    altitude = (double_integrator, unit_input, np.array([[-KZ1, -KZ2]]))
    heading = (double_integrator, unit_input, np.array([[-D1, -D2]]))
    return [tilt, altitude, heading]


def spectral_radius(h: float) -> float:
    """Spectral radius of the one-step map of the whole loop (the largest of its channels)."""
    radii = []
    for A, B, K in channels():
        n, m = B.shape
        augmented = np.zeros((n + m, n + m))
        augmented[:n, :n], augmented[:n, n:] = A, B
        step = scipy.linalg.expm(augmented * h)
        radii.append(np.abs(np.linalg.eigvals(step[:n, :n] + step[:n, n:] @ K)).max())
    return float(max(radii))


def largest_stable_step() -> float:
    """The step at which the spectral radius reaches 1 (bracketed between 0.1 s, stable, and 0.5 s)."""
    return scipy.optimize.brentq(lambda h: spectral_radius(h) - 1.0, 0.1, 0.5, xtol=1e-15, rtol=1e-15)


def continuous_poles() -> np.ndarray:
    """Eigenvalues of ``A + B K`` of every channel (y counted with x)."""
    return np.concatenate([np.linalg.eigvals(A + B @ K) for A, B, K in channels()])
