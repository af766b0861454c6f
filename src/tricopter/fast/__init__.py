"""The compiled path (numba): the same physics on the same flat layouts as the readable code.

Work in progress (issue 5): the truth plant and its RK4 step are here and are tested equal to
``tricopter.dynamics``; compiled sensors, disturbances, controllers and the batched engine follow.
"""

from .params import PARAM_NAMES, PARAM_SIZE, pack_vehicle
from .plant import derivatives_fast, rk4_step_fast

__all__ = ["PARAM_NAMES", "PARAM_SIZE", "derivatives_fast", "pack_vehicle", "rk4_step_fast"]
