"""pogema: B copies of a ``pogema_v0`` env looped in Python (pogema has no batched API), random actions, each
copy reset when its episode ends; timed by ``uavbench bench env --peers`` with this venv's interpreter.

Cells: ``{"env": "pogema", "size": N, "density": d, "agents": U, "copies": B, "obs_radius": r}``; copy ``i``
is seeded ``i``. Every step returns each agent's (3, 2r + 1, 2r + 1) observation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pogema
from _protocol import Stepper, serve
from pogema import GridConfig, pogema_v0


def build(cell: dict[str, Any]) -> Stepper:
    """The stepper of one cell."""
    B, U = int(cell["copies"]), int(cell["agents"])
    envs = [pogema_v0(GridConfig(num_agents=U, size=int(cell["size"]), density=float(cell["density"]),
                                 obs_radius=int(cell["obs_radius"]), seed=i)) for i in range(B)]
    for e in envs:
        e.reset()
    rng = np.random.default_rng(0)
    n_actions = len(GridConfig().MOVES)

    def step() -> None:
        acts = rng.integers(0, n_actions, (B, U)).tolist()
        for e, a in zip(envs, acts, strict=True):
            _, _, term, trunc, _ = e.step(a)
            if all(term) or all(trunc):
                e.reset()

    return step, B * U


if __name__ == "__main__":
    serve(build, {"pogema": pogema.__version__, "numpy": np.__version__})
