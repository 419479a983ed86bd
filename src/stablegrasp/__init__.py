"""stablegrasp: grasp a chosen target out of clutter, pushing neighbours aside when needed.

The data flow (README, "The method as implemented"): perception -> task planner -> motion planner -> wrist depth ->
heightmap -> entropy gate -> Q-networks with action prior -> primitive -> reward -> replay -> trainer.

Importing the package registers one Gymnasium env per object set, ``stablegrasp/TargetGrasp-<Set>-v0``
(:data:`ENV_IDS`; :mod:`stablegrasp.gym`).
"""

__version__ = "0.8.19"

import gymnasium

from stablegrasp.config import OBJECT_SETS

ENV_IDS = {name: f"stablegrasp/TargetGrasp-{name.capitalize()}-v0" for name in OBJECT_SETS}

# Here rather than in stablegrasp.gym: world/scene_cache.py imports this package, so importing the
# env's module from here would make the world layer import one above learning. The entry point is a
# name, imported by gymnasium.make: registering loads neither MuJoCo nor torch.
for _name, _id in ENV_IDS.items():
    gymnasium.register(id=_id, entry_point="stablegrasp.gym:make_env", kwargs={"objects": _name})
