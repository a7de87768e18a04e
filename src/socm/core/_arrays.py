"""The array types of the core's signatures: float64 values, int64 indices and
boolean masks, the dtypes the compiled kernels are compiled for (another dtype
would compile another specialisation)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["F64", "I64", "Bools"]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
Bools = NDArray[np.bool_]
