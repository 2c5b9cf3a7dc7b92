"""The exact solution of the piecewise-linear model, sampled on any time grid.

Between contact changes the model is linear. In displacements u = x - x0 (m) and
velocities v (m/s), with z = (u, v):
    z' = A_s z + b_s,   A_s = [[0, I], [-M^-1 K_s, -M^-1 C_s]],   b_s = [0, M^-1 f_s]
where s is the contact state: free (K_s, C_s the chain's; f_s = 0), or in contact (the
wall's k_w and c_w added on the front mass, f_s = -k_w gap on it: the wall force
k_w p - c_w v_0 with p = -gap - u_0). The augmented matrix [[A_s, b_s], [0, 0]] carries
the constant term exactly, so z(t + h) = expm(h [[A_s, b_s], [0, 0]]) (z, 1).

Contact starts when p rises through 0 and ends when it falls through 0. The solution is
advanced in substeps of at most pi / (20 omega_max), a twentieth of the fastest
half-period, whatever the output grid; each change is located by Brent's method on the
exact solution inside the substep where p changes sign, and the solution restarts there in
the other state. Limits, said plainly: linear springs and dampers only; a contact shorter
than one substep is not seen; a wall damper's clamp at zero force is not modelled
(c_w = 0 in every scenario file, where the solution is exact).
"""

from __future__ import annotations

import numba
import numpy as np

from .integrators.forces import accelerations, parameters
from .model import Model, ModelError, damping_matrix, natural_frequencies, stiffness_matrix
from .trajectory import Trajectory


def augmented(model: Model, contact: bool) -> np.ndarray:
    """The (2n+1) x (2n+1) matrix [[A_s, b_s], [0, 0]] of contact state `contact`."""
    n = model.n
    minv = 1.0 / model.mass
    K, C = stiffness_matrix(model, wall=contact), damping_matrix(model, wall=contact)
    G = np.zeros((2 * n + 1, 2 * n + 1))
    G[:n, n:2 * n] = np.eye(n)
    G[n:2 * n, :n] = -minv[:, None] * K
    G[n:2 * n, n:2 * n] = -minv[:, None] * C
    if contact:
        G[n, 2 * n] = -model.wall_stiffness * model.gap * minv[0]
    return G


def _penetration(model: Model, z: np.ndarray) -> float:
    return -model.gap - z[0]


def _initial_contact(model: Model) -> bool:
    if model.wall_bonded:
        return True
    p0, rate = -model.gap, -model.v0[0]
    return p0 > 0 or (p0 == 0 and rate > 0)


def detection_step(model: Model) -> float:
    """Largest substep, s, in which contact changes are searched: pi / (20 omega_max)."""
    return float(np.pi / (20 * natural_frequencies(model, wall=True)[-1]))


def propagate(model: Model, times: np.ndarray) -> np.ndarray:
    """States z = (u, v, 1) at `times` (s, ascending, times[0] = 0), shape (len, 2n + 1)."""
    import scipy.linalg  # on use: the commands that never ask for an exact solution need not import it

    n = model.n
    h_max = detection_step(model)
    G = {s: augmented(model, s) for s in (False, True)}
    cache: dict[tuple[bool, float], np.ndarray] = {}

    def flow(state: bool, h: float) -> np.ndarray:
        key = (state, h)
        if key not in cache:
            cache[key] = scipy.linalg.expm(G[state] * h)
        return cache[key]

    Z = np.empty((len(times), 2 * n + 1))
    z = np.concatenate([np.zeros(n), model.v0, [1.0]])
    state = _initial_contact(model)
    Z[0] = z
    for j in range(1, len(times)):
        pieces = max(1, int(np.ceil((times[j] - times[j - 1]) / h_max - 1e-9)))
        edges = np.linspace(times[j - 1], times[j], pieces + 1)
        for t, t_end in zip(edges[:-1], edges[1:]):
            z, state = _advance(model, G, flow, z, state, t, t_end)
        Z[j] = z
    return Z


def _advance(model: Model, G, flow, z: np.ndarray, state: bool, t: float, t_end: float):
    """z from t to t_end (s), switching contact state where p crosses 0; returns (z, state)."""
    import scipy.linalg
    import scipy.optimize

    while True:
        h = t_end - t
        nxt = flow(state, h) @ z
        if model.wall_bonded or (_penetration(model, nxt) > 0) == state:
            return nxt, state
        # The change lies in (t, t_end): find it on the exact solution, restart there.
        g = lambda tau, G_s=G[state], z=z: _penetration(model, scipy.linalg.expm(G_s * tau) @ z)  # noqa: E731
        lo = h * 1e-9 if g(0.0) == 0.0 else 0.0  # starting on the wall: step off it a little first
        tau = scipy.optimize.brentq(g, lo, h, xtol=1e-16, rtol=4 * np.finfo(float).eps)
        z = scipy.linalg.expm(G[state] * tau) @ z
        t += tau
        state = not state
        if t >= t_end:
            return z, state


def solve_exact(model: Model, times: np.ndarray | None = None) -> Trajectory:
    """The exact solution of `model`, sampled at `times` (s; default the model's step grid)."""
    import scipy

    if not model.is_linear:
        raise ValueError("the exact solution covers linear models only; this one has "
                         + ("elastic-plastic springs" if model.has_crush else "an occupant on a belt"
                            if model.occupant is not None else f"a {model.wall_law} wall"))
    if times is None:
        times = np.arange(model.n_steps + 1) * model.step
    times = np.asarray(times, dtype=float)
    Z = propagate(model, times)
    n = model.n
    x, v = model.x0 + Z[:, :n], np.ascontiguousarray(Z[:, n:2 * n])
    if n > 1:
        short = np.diff(x, axis=1) - model.min_lengths
        if (short < 0).any():
            j, i = np.unravel_index(int(np.argmin(short)), short.shape)
            raise ModelError("--method", f"the exact solution has no stack-up contact, and segment {i} reaches "
                             f"{(short[j, i] + model.min_lengths[i]) * 1e3:.4g} mm at {times[j]:.4g} s, below its "
                             f"minimum {model.min_lengths[i] * 1e3:.4g} mm; use --method continuous")
    a = np.empty_like(v)
    force = np.empty(len(times))
    args = parameters(model)
    for j in range(len(times)):
        force[j] = accelerations(x[j], v[j], *args, a[j])
    return Trajectory(t=times, x=x, v=v, a=a, wall_force=force, engine="reference", variant="exact",
                      versions={"scipy": scipy.__version__, "numba": numba.__version__},
                      settings={"method": "exact", "dt": float(times[1] - times[0]) if len(times) > 1 else 0.0,
                                "propagation": "scipy.linalg.expm per contact state, contact changes by brentq"})
