"""First-order Sugeno ANFIS (Jang 1993) with a grid partition: the paper's Sec. 3.2, Eqs. 24-28.

Trained like MATLAB's ``anfis`` (:mod:`~controllers.anfis.fit`), saved as readable JSON
(:mod:`~controllers.anfis.fileformat`).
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
