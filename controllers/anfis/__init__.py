"""First-order Sugeno ANFIS (Jang 1993) with grid partition, in numpy: the paper's Sec. 3.2.

The network of the paper's Eqs. 24-28 (:mod:`~controllers.anfis.model`),
trained like MATLAB's ``anfis`` (the paper's tool, Table 2): hybrid learning
(least squares for the consequents, :mod:`~controllers.anfis.lstsq`, and a
step on the premise) or pure back-propagation, with MATLAB's step-size rule
and best-epoch selection; by default the step's direction is a trust-region
Gauss-Newton direction instead of MATLAB's plain gradient
(:mod:`~controllers.anfis.fit`; ``direction="gradient"`` is MATLAB's).
Parameters are saved as readable JSON (:mod:`~controllers.anfis.fileformat`).
"""

from controllers.anfis.fileformat import FORMAT_NAME, FORMAT_VERSION, ANFISFormatError
from controllers.anfis.fit import DIRECTIONS, FIT_METHODS, FitHistory
from controllers.anfis.model import ANFIS
from controllers.anfis.parameters import MF_TYPES

__all__ = [
    "ANFIS",
    "ANFISFormatError",
    "FitHistory",
    "MF_TYPES",
    "FIT_METHODS",
    "DIRECTIONS",
    "FORMAT_NAME",
    "FORMAT_VERSION",
]
