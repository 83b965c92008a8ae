"""An independent slow reference for the CTR model: SciPy solve_ivp + root on the same equations.

Used by the tests (and as the baseline of the CTR benchmark in a checkout). It shares no code with
continuumkit.kinematics.concentric_tube beyond geometry.hat and geometry.rot_z.
"""

import itertools

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root

from continuumkit import geometry


def reference_solve(tubes, beta, alpha, F, M, x0=None):
    """Shooting with DOP853 on each interval between transition points and MINPACK's hybrd.

    State: p (3), R (9, row-major), psi (n), uz (n), m (3), and the elastic energy stored in
    [0, s] (1). Written from the model's equations (Rucker et al. 2010), separately from the
    JAX implementation. Unknowns x = [u_z(0) (n), m_xy(0) [N m] (2)], from ``x0`` (zero by
    default).

    Returns:
        (tip position, SciPy's root result, elastic energy of the solution [J]): the bending
        and torsion energy sum_i integral of k_i |u_i,xy - u*_i|^2 / 2 + c_i u_iz^2 / 2 over
        every tube, the straight transmission behind the base (length -beta_i) included.
    """
    n = len(tubes)
    k = np.array(
        [t.youngs_modulus * np.pi * (t.outer_diameter**4 - t.inner_diameter**4) / 64 for t in tubes]
    )
    c = np.array(
        [t.shear_modulus * np.pi * (t.outer_diameter**4 - t.inner_diameter**4) / 32 for t in tubes]
    )
    kap = np.array([t.curvature for t in tubes])
    ends = beta + np.array([t.straight_length + t.curved_length for t in tubes])
    curve_start = beta + np.array([t.straight_length for t in tubes])
    L = ends.max()
    cuts = sorted({0.0, L, *[x for x in np.concatenate([ends, curve_start]) if 0 < x < L]})

    def rhs(s, y, present, curved):
        R = y[3:12].reshape(3, 3)
        psi, uz, m = y[12 : 12 + n], y[12 + n : 12 + 2 * n], y[12 + 2 * n : 15 + 2 * n]
        theta = psi - psi[0]
        ustar = np.where(curved, kap, 0.0)
        K = k[present].sum()
        mb = R.T @ m
        u_xy = mb[:2].copy()
        for i in np.flatnonzero(present):
            u_xy += k[i] * np.array([np.cos(theta[i]), np.sin(theta[i])]) * ustar[i]
        u_xy /= K
        u1 = np.array([u_xy[0], u_xy[1], uz[0]])
        duz, energy = np.zeros(n), 0.0
        for i in np.flatnonzero(present):
            ct, st = np.cos(theta[i]), np.sin(theta[i])
            ui = np.array([[ct, st], [-st, ct]]) @ u_xy  # Rz(theta)^T u_xy
            energy += 0.5 * k[i] * ((ui[0] - ustar[i]) ** 2 + ui[1] ** 2) + 0.5 * c[i] * uz[i] ** 2
            if curved[i]:
                duz[i] = (k[i] / c[i]) * (ui[0] * 0.0 - ui[1] * ustar[i])
        dp = R[:, 2]
        dR = (R @ geometry.hat(u1)).ravel()
        return np.concatenate([dp, dR, uz, duz, -np.cross(dp, F), [energy]])

    def integrate(x):
        uz0 = x[:n]
        psi0 = alpha - beta * uz0
        m0 = np.array([x[n], x[n + 1], np.sum(c * uz0)])
        behind = np.sum(0.5 * c * uz0**2 * -beta)  # torsion of the transmissions behind s = 0
        R0 = geometry.rot_z(psi0[0]).ravel()
        y = np.concatenate([np.zeros(3), R0, psi0, uz0, m0, [behind]])
        for a, b in itertools.pairwise(cuts):
            mid = 0.5 * (a + b)
            present = mid < ends
            curved = present & (mid > curve_start)
            sol = solve_ivp(
                rhs, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-14, args=(present, curved)
            )
            y = sol.y[:, -1]
        return y

    def residual(x):
        y = integrate(x)
        R = y[3:12].reshape(3, 3)
        uz, m = y[12 + n : 12 + 2 * n], y[12 + 2 * n : 15 + 2 * n]
        last = int(np.argmax(ends))
        r = uz.copy()
        r[last] = c[last] * uz[last] - (R.T @ M)[2]
        return np.concatenate([r, (R.T @ (m - M))[:2]])

    start = np.zeros(n + 2) if x0 is None else np.asarray(x0, dtype=float)
    sol = root(residual, start, method="hybr", options={"xtol": 1e-13})
    y = integrate(sol.x)
    return y[:3], sol, y[-1]
