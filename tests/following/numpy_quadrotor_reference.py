"""Slow, plain-numpy reference of one quadrotor and its geometric controller (tests only).

Written from the equations (Lee, Leok, McClamroch 2010, z up, the paper's e_x = x_d - x) with
numpy matrices, np.cross and an SVD projection onto SO(3), independently of the tuple arithmetic
of the numba kernels, so that the kernels can be checked against it number for number.
"""

from __future__ import annotations

import numpy as np

E3 = np.array([0.0, 0.0, 1.0])


def hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee(s):
    return np.array([s[2, 1], s[0, 2], s[1, 0]])


def unit_derivatives(u, du, ddu):
    """b = u/|u|, b', b'' by differentiating b |u| = u twice (solved for b', b'')."""
    n = np.linalg.norm(u)
    b = u / n
    # n' = b . u', then b' = (u' - n' b)/n
    n1 = b @ du
    b1 = (du - n1 * b) / n
    # n'' = b' . u' + b . u'', then b'' = (u'' - 2 n' b' - n'' b)/n
    n2 = b1 @ du + b @ ddu
    b2 = (ddu - 2 * n1 * b1 - n2 * b) / n
    return b, b1, b2


def controller(x, v, R, W, ref, yaw, m, J, g, kx, kv, kR, kW):
    """Returns f, M, x_pf (9,), Rc, Wc, e_W, dWc for one vehicle; ref (5, 3), yaw (3,)."""
    kx, kv, kR, kW = (np.diag(np.broadcast_to(k, (3,))) for k in (kx, kv, kR, kW))
    xd, xd1, xd2, xd3, xd4 = ref
    ex = xd - x
    ev = xd1 - v
    A = kx @ ex + kv @ ev + m * g * E3 + m * xd2
    b3 = R @ E3
    f = A @ b3
    acc_nominal = f / m * b3 - g * E3
    ea = xd2 - acc_nominal
    dA = kx @ ev + kv @ ea + m * xd3
    db3 = R @ hat(W) @ E3
    df = dA @ b3 + A @ db3
    ej = xd3 - (df * b3 + f * db3) / m
    ddA = kx @ ea + kv @ ej + m * xd4

    b3c, db3c, ddb3c = unit_derivatives(A, dA, ddA)
    psi, dpsi, ddpsi = yaw
    b1d = np.array([np.cos(psi), np.sin(psi), 0.0])
    db1d = dpsi * np.array([-np.sin(psi), np.cos(psi), 0.0])
    ddb1d = ddpsi * np.array([-np.sin(psi), np.cos(psi), 0.0]) - dpsi**2 * b1d
    C = np.cross(b3c, b1d)
    dC = np.cross(db3c, b1d) + np.cross(b3c, db1d)
    ddC = np.cross(ddb3c, b1d) + 2 * np.cross(db3c, db1d) + np.cross(b3c, ddb1d)
    b2c, db2c, ddb2c = unit_derivatives(C, dC, ddC)
    b1c = np.cross(b2c, b3c)
    db1c = np.cross(db2c, b3c) + np.cross(b2c, db3c)
    ddb1c = np.cross(ddb2c, b3c) + 2 * np.cross(db2c, db3c) + np.cross(b2c, ddb3c)
    Rc = np.column_stack([b1c, b2c, b3c])
    dRc = np.column_stack([db1c, db2c, db3c])
    ddRc = np.column_stack([ddb1c, ddb2c, ddb3c])
    Wc = vee(Rc.T @ dRc)
    Wc_hat = hat(Wc)
    dWc = vee(Rc.T @ ddRc - Wc_hat @ Wc_hat)

    eR = 0.5 * vee(Rc.T @ R - R.T @ Rc)
    eW = W - R.T @ Rc @ Wc
    M = -kR @ eR - kW @ eW + np.cross(W, J @ W) - J @ (hat(W) @ R.T @ Rc @ Wc - R.T @ Rc @ dWc)
    return f, M, np.concatenate([ex, ev, eR]), Rc, Wc, eW, dWc


def saturate(f, M, B, umin, umax):
    u = np.clip(np.linalg.solve(B, np.concatenate([[f], M])), umin, umax)
    w = B @ u
    return w[0], w[1:]


def derivative(x, v, R, W, f, M, m, J, g):
    return v, f / m * R @ E3 - g * E3, R @ hat(W), np.linalg.solve(J, M - np.cross(W, J @ W))


def project_so3(R):
    u, _, vt = np.linalg.svd(R)
    return u @ vt


def rk4(x, v, R, W, f, M, m, J, g, h):
    s = (x, v, R, W)
    k1 = derivative(*s, f, M, m, J, g)
    k2 = derivative(*(a + 0.5 * h * k for a, k in zip(s, k1, strict=True)), f, M, m, J, g)
    k3 = derivative(*(a + 0.5 * h * k for a, k in zip(s, k2, strict=True)), f, M, m, J, g)
    k4 = derivative(*(a + h * k for a, k in zip(s, k3, strict=True)), f, M, m, J, g)
    new = [
        a + h / 6 * (p + 2 * q + 2 * r + w) for a, p, q, r, w in zip(s, k1, k2, k3, k4, strict=True)
    ]
    new[2] = project_so3(new[2])
    return tuple(new)


def track(params, gains, x, v, R, W, reference, yaw, dt, disturbance=None):
    """One vehicle along reference (K+1, 5, 3), yaw (K+1, 3); disturbance(t) -> (4,)."""
    m, J, g = params.mass_kg, params.inertia_kgm2, params.gravity_mps2
    B = params.allocation_matrix()
    xs, x_pfs = [], []
    for k in range(reference.shape[0] - 1):
        f, M, x_pf, *_ = controller(
            x, v, R, W, reference[k], yaw[k], m, J, g,
            gains.k_x, gains.k_v, gains.k_R, gains.k_Omega,
        )  # fmt: skip
        f, M = saturate(f, M, B, params.rotor_thrust_min_n, params.rotor_thrust_max_n)
        if disturbance is not None:
            d = disturbance(k * dt)
            f, M = f + d[0], M + d[1:]
        xs.append(np.concatenate([x, v, R.ravel(), W]))
        x_pfs.append(x_pf)
        x, v, R, W = rk4(x, v, R, W, f, M, m, J, g, dt)
    xs.append(np.concatenate([x, v, R.ravel(), W]))
    return np.array(xs), np.array(x_pfs)
