"""Units: angles are radians inside the package; ``x * DEG`` turns degrees into them."""

import math

__all__ = ["DEG"]

#: one degree in radians
DEG = math.pi / 180.0
