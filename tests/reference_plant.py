"""An independent reference for the plant: scipy's solve_ivp with terminal events.

Written from the equations alone (no code shared with halfquad_gym.dynamics), with
tight tolerances, to check the exact closed-form core.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp


def simulate(p, u_seq, dt, psi0=0.0):
    """Yaw, rate and lag voltage after each period of ZOH voltages ``u_seq``."""
    Jy, Dy, b2 = p.Jy, p.Dy, -2.0 * p.Kyp
    lag, Fc, Fs = p.thrust_lag, p.coulomb_friction, p.static_friction
    x = np.array([psi0, 0.0, 0.0])
    mode = 0.0  # 0 = stuck, +-1 = moving in that direction
    out = []
    opts = dict(rtol=1e-12, atol=1e-14, method="DOP853")
    for u in u_seq:
        u = float(np.clip(u, -p.voltage_limit, p.voltage_limit))
        if p.thrust_rolloff > 0:
            u = p.thrust_rolloff * np.tanh(u / p.thrust_rolloff)
        if lag == 0:
            x[2] = u
        t = 0.0
        while t < dt * (1 - 1e-13):
            if mode == 0 and abs(b2 * x[2]) > Fs:
                mode = np.sign(b2 * x[2])

            def vdot(y, u=u):
                return (u - y[2]) / lag if lag > 0 else 0.0

            if mode == 0:

                def f(tt, y):
                    return [0.0, 0.0, vdot(y)]

                def ev(tt, y):
                    return abs(b2 * y[2]) - Fs

            else:
                m = mode

                def f(tt, y, m=m):
                    return [y[1], (b2 * y[2] - Dy * y[1] - Fc * m) / Jy, vdot(y)]

                def ev(tt, y):
                    return y[1]

                ev.direction = -m
            ev.terminal = True
            sol = solve_ivp(f, (t, dt), x, events=ev, **opts)
            x = sol.y[:, -1].copy()
            if sol.status == 1:  # an event ended the segment
                if mode == 0:
                    mode = np.sign(b2 * u)
                else:
                    x[1] = 0.0
                    mode = np.sign(b2 * x[2]) if abs(b2 * x[2]) > Fs else 0.0
            t = sol.t[-1]
        out.append(x.copy())
    return np.array(out)
