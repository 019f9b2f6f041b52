"""Gymnasium registration of `etruck_opt/Fleet-v0`, done by `import etruck_opt`.

The entry point is a string, so registering imports neither the simulator nor torch or pyomo;
`gymnasium.make` imports `etruck_opt.sim.env` when an environment is made.
"""
from __future__ import annotations

import gymnasium

ENV_ID = "etruck_opt/Fleet-v0"
ENTRY_POINT = "etruck_opt.sim.env:EtruckEnv"


def register_env() -> None:
    """Register `ENV_ID` with Gymnasium (once; a second call changes nothing)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT)


register_env()
