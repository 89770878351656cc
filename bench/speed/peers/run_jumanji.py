"""jumanji's Cleaner (``routing.cleaner``), B copies under ``jax.jit`` + ``jax.vmap``: the step and the
observation it returns, timed by ``uavbench bench env --peers`` with this venv's interpreter.

Cells: ``{"env": "cleaner", "rows": R, "cols": C, "agents": U, "copies": B, "actions": "host"|"jit"}``.
``host``: ``jit(vmap(env.step))`` called with a (B, U) int32 array of random actions drawn by numpy every
step (as this repo's side draws its actions), the state and the observation awaited; ``jit``: the actions
drawn by ``jax.random`` inside the same compiled function, the state and key donated (nothing leaves the
device but the observation).
"""

from __future__ import annotations

from typing import Any

import jax
import jumanji
import numpy as np
from _protocol import Stepper, serve
from jumanji.environments import Cleaner
from jumanji.environments.routing.cleaner.generator import RandomGenerator


def build(cell: dict[str, Any]) -> Stepper:
    """The stepper of one cell (compiled on a first step)."""
    B, U = int(cell["copies"]), int(cell["agents"])
    if cell["actions"] not in ("host", "jit"):
        raise ValueError(f"actions must be host or jit, got {cell['actions']!r}")
    env = Cleaner(generator=RandomGenerator(num_rows=int(cell["rows"]), num_cols=int(cell["cols"]), num_agents=U))
    state, _ = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), B))
    box: dict[str, Any] = {"state": state, "key": jax.random.PRNGKey(1)}
    if cell["actions"] == "host":
        step = jax.jit(jax.vmap(env.step))
        rng = np.random.default_rng(0)

        def host() -> None:
            box["state"], ts = step(box["state"], rng.integers(0, 4, (B, U)).astype(np.int32))
            jax.block_until_ready((box["state"], ts))

        return host, B * U

    def one(state: Any, key: Any) -> Any:
        key, k = jax.random.split(key)
        state, ts = jax.vmap(env.step)(state, jax.random.randint(k, (B, U), 0, 4))
        return state, ts.observation, key

    fused = jax.jit(one, donate_argnums=(0, 1))

    def in_jit() -> None:
        box["state"], obs, box["key"] = fused(box["state"], box["key"])
        jax.block_until_ready((box["state"], obs))

    return in_jit, B * U


if __name__ == "__main__":
    serve(build, {"jumanji": jumanji.__version__, "jax": jax.__version__, "numpy": np.__version__,
                  "backend": jax.default_backend()})
