"""stablegrasp: grasp a chosen target out of clutter, pushing neighbours aside when needed.

The data flow (README, "The method as implemented"): perception -> task planner -> motion planner -> wrist depth ->
heightmap -> entropy gate -> Q-networks with action prior -> primitive -> reward -> replay -> trainer.
"""

__version__ = "0.5.0"
