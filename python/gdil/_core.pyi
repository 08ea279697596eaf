# Hand-written stubs of the Rust extension gdil._core (crates/gdil-py).
# Arrays are float64, C order; shapes are given in each docstring.

import numpy as np
import numpy.typing as npt

__version__: str

Array = npt.NDArray[np.float64]
