"""An independent solution of the model for the tests: scipy's DOP853 at tight tolerance,
restarted at every contact change found by its event location."""

import numpy as np
from scipy.integrate import solve_ivp

from crashval.reference import Model, Trajectory
from crashval.reference.model import damping_matrix, stiffness_matrix


def solve_ivp_events(model: Model, times: np.ndarray, rtol: float = 1e-13) -> Trajectory:
    n, minv = model.n, 1.0 / model.mass
    K0, C0 = stiffness_matrix(model, wall=False), damping_matrix(model, wall=False)

    def rhs(t, z):
        u, v = z[:n], z[n:]
        f = -K0 @ u - C0 @ v
        p = -model.gap - u[0]
        if contact:
            f[0] += model.wall_stiffness * p
        return np.concatenate([v, minv * f])

    def wall(t, z):
        return -model.gap - z[0]

    z = np.concatenate([np.zeros(n), model.v0])
    contact = model.gap == 0 and model.v0[0] < 0
    t0, pieces = 0.0, []
    while t0 < times[-1]:
        wall.terminal, wall.direction = True, (-1 if contact else 1)
        sol = solve_ivp(rhs, (t0, times[-1]), z, method="DOP853", rtol=rtol, atol=1e-15,
                        events=wall, dense_output=True)
        end = sol.t_events[0][0] if sol.t_events[0].size else times[-1]
        pieces.append((t0, end, sol.sol))
        t0, z = end, sol.sol(end)
        contact = not contact
    Z = np.empty((len(times), 2 * n))
    for j, t in enumerate(times):
        start, end, dense = next(p for p in pieces if p[0] <= t <= p[1])
        Z[j] = dense(t)
    x, v = model.x0 + Z[:, :n], Z[:, n:]
    force = model.wall_stiffness * np.clip(-x[:, 0], 0, None)
    return Trajectory(t=times, x=x, v=v, a=np.zeros_like(v), wall_force=force, engine="solve_ivp")
