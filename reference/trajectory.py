"""The one trajectory type every engine returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Sampled state of every mass at every step, t_0 = 0 ... t_N = N dt.

    t: s, shape (N+1,); x: absolute positions, m, (N+1, n), wall face at x = 0;
    v: m/s and a: m/s^2, (N+1, n), negative toward the wall;
    wall_force: N, (N+1,), the compressive force the wall exerts on the front mass (>= 0).
    Each engine reports its own v, a and wall force at its sample times (for example
    Exudyn's velocity Verlet velocities are not the semi-implicit Euler ones): no engine's
    output is corrected to look like another's.
    engine, variant: what produced it; versions: package -> version; settings: every
    setting that changes results.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    wall_force: np.ndarray
    engine: str
    variant: str = ""
    versions: dict[str, str] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    occupant_x: np.ndarray | None = None  # m, (N+1,): the occupant's absolute position, if any
    occupant_v: np.ndarray | None = None  # m/s
    occupant_a: np.ndarray | None = None  # m/s^2

    def __post_init__(self) -> None:
        samples = self.t.shape[0]
        for name in ("x", "v", "a"):
            shape = getattr(self, name).shape
            if len(shape) != 2 or shape[0] != samples:
                raise ValueError(f"Trajectory.{name}: shape {shape}, expected ({samples}, n)")
        if self.wall_force.shape != (samples,):
            raise ValueError(f"Trajectory.wall_force: shape {self.wall_force.shape}, expected ({samples},)")

    @property
    def name(self) -> str:
        """Run name: `engine` or `engine:variant`."""
        return f"{self.engine}:{self.variant}" if self.variant else self.engine

    @property
    def dt(self) -> float:
        """Sample spacing, s."""
        return float(self.t[1] - self.t[0])


_ARRAYS = ("t", "x", "v", "a", "wall_force")
_OCCUPANT = ("occupant_x", "occupant_v", "occupant_a")


def save(path, trajectories: dict[str, Trajectory]) -> None:
    """Write named trajectories to one .npz file (float64, every sample), with their engine,
    variant, versions and settings as JSON. Not compressed: zlib takes a float history by
    under a fifth, for more time than the runs themselves (0.8 s for the seed's four)."""
    import json

    arrays = {f"run{i}_{key}": getattr(traj, key) for i, traj in enumerate(trajectories.values())
              for key in _ARRAYS + _OCCUPANT if getattr(traj, key) is not None}
    meta = [{"name": name, "engine": t.engine, "variant": t.variant, "versions": t.versions, "settings": t.settings}
            for name, t in trajectories.items()]
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)


def load(path) -> dict[str, Trajectory]:
    """Read what `save` wrote: run name -> Trajectory, in the saved order."""
    import json

    with np.load(path) as data:
        meta = json.loads(str(data["meta"]))
        return {m["name"]: Trajectory(**{key: data[f"run{i}_{key}"] for key in _ARRAYS + _OCCUPANT
                                         if f"run{i}_{key}" in data},
                                      engine=m["engine"], variant=m["variant"], versions=m["versions"],
                                      settings=m["settings"])
                for i, m in enumerate(meta)}
