"""Names and array types shared across wbqp: the four limbs of the paper, the feet, the
hands."""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

LimbName = Literal["left_foot", "right_foot", "left_hand", "right_hand"]
LIMBS: tuple[LimbName, ...] = ("left_foot", "right_foot", "left_hand", "right_hand")
FootName = Literal["left_foot", "right_foot"]
FEET: tuple[FootName, ...] = ("left_foot", "right_foot")
HANDS: tuple[LimbName, ...] = ("left_hand", "right_hand")

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
