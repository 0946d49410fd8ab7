"""Checked ANFIS parameters and data (ControllerConfigError naming the value and what is valid), the initial grid."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from controllers.types import ControllerConfigError

#: Largest magnitude of any parameter: keeps (x - c) / width and p . x + s finite for inputs up to 1e200.
PARAMETER_LIMIT = 1e100
#: Smallest MF width: 1 / width must stay finite.
MIN_WIDTH = 1e-100
#: Most rules of a grid (the incidence matrix and a batch's strengths are dense).
MAX_RULES = 100_000
#: MF types: ``gaussian`` exp(-(x-c)^2 / (2 sigma^2)), ``bell`` 1 / (1 + |(x-c)/a|^(2b)).
MF_TYPES = ("gaussian", "bell")


def check_mf_type(mf_type: str) -> str:
    """``mf_type`` if it is one of :data:`MF_TYPES`."""
    if mf_type not in MF_TYPES:
        raise ControllerConfigError(f"Unknown mf_type {mf_type!r}. Available: {', '.join(MF_TYPES)}")
    return mf_type


def as_finite_vector(values: Any, what: str) -> np.ndarray:
    """``values`` as a non-empty 1-D float array of finite numbers within +-:data:`PARAMETER_LIMIT`."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ControllerConfigError(
            f"{what} must be a non-empty 1-D sequence of numbers, got {short_repr(values)}"
        ) from None
    if arr.ndim != 1 or arr.size == 0:
        raise ControllerConfigError(f"{what} must be a non-empty 1-D sequence of numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ControllerConfigError(f"{what} must be finite numbers (no NaN or inf), got {short_repr(arr.tolist())}")
    if np.any(np.abs(arr) > PARAMETER_LIMIT):
        raise ControllerConfigError(f"{what} must be within +-{PARAMETER_LIMIT:g}, got {short_repr(arr.tolist())}")
    return arr


def n_mfs_per_input(n_mfs: int | Sequence[int], n_inputs: int) -> tuple[int, ...]:
    """The number of MFs of each input from one count for all or one count per input, each >= 1."""
    counts = (n_mfs,) * n_inputs if isinstance(n_mfs, (int, np.integer)) else tuple(n_mfs)
    if len(counts) != n_inputs:
        raise ControllerConfigError(f"n_mfs must be an int or one count per input ({n_inputs}), got {n_mfs!r}")
    for count in counts:
        if not isinstance(count, (int, np.integer)) or isinstance(count, bool) or count < 1:
            raise ControllerConfigError(f"n_mfs must be integers >= 1, got {n_mfs!r}")
    return tuple(int(c) for c in counts)


def check_inputs(X: Any, n_inputs: int | None, what: str) -> np.ndarray:
    """Input samples as a finite (n >= 1, n_inputs) float array."""
    arr = np.asarray(X, dtype=float)
    if arr.ndim != 2 or arr.shape[0] == 0 or (n_inputs is not None and arr.shape[1] != n_inputs):
        cols = "n_inputs" if n_inputs is None else str(n_inputs)
        raise ControllerConfigError(f"{what} must have shape (n, {cols}) with n >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ControllerConfigError(f"{what} must be finite ({int(np.sum(~np.isfinite(arr)))} NaN/inf values)")
    return arr


def check_targets(y: Any, n: int, what: str) -> np.ndarray:
    """Targets as a finite (n,) float array, one per input sample."""
    arr = np.asarray(y, dtype=float)
    if arr.shape != (n,):
        raise ControllerConfigError(f"{what} must have shape ({n},) to match the inputs, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ControllerConfigError(f"{what} must be finite ({int(np.sum(~np.isfinite(arr)))} NaN/inf values)")
    return arr


def check_number(value: Any, what: str, valid: Callable[[float], bool], description: str) -> None:
    """Refuse anything but a finite real number for which ``valid`` holds (``description`` says what that is)."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.number))
        or not math.isfinite(value)
        or not valid(value)
    ):
        raise ControllerConfigError(f"{what} must be a finite number {description}, got {value!r}")


def centres_and_widths(centers: Any, widths: Any) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per-input MF centres and widths as finite vectors of equal length, widths > 0."""
    if isinstance(centers, np.ndarray) and centers.ndim == 2:
        centers = list(centers)
    if isinstance(widths, np.ndarray) and widths.ndim == 2:
        widths = list(widths)
    if len(centers) == 0 or len(widths) != len(centers):
        raise ControllerConfigError(
            f"centers and widths need one entry per input (at least one), got {len(centers)} and {len(widths)}"
        )
    c_list = [as_finite_vector(c, f"centers[{i}]") for i, c in enumerate(centers)]
    w_list = [as_finite_vector(w, f"widths[{i}]") for i, w in enumerate(widths)]
    for i, (c, w) in enumerate(zip(c_list, w_list)):
        if w.shape != c.shape:
            raise ControllerConfigError(
                f"widths[{i}] has {w.size} values but centers[{i}] has {c.size} (one width per centre)"
            )
        if np.any(w < MIN_WIDTH):
            raise ControllerConfigError(f"widths[{i}] must be >= {MIN_WIDTH:g} (and > 0), got {short_repr(w.tolist())}")
    return c_list, w_list


def bell_slopes(slopes: Any, c_list: list[np.ndarray]) -> list[np.ndarray]:
    """Per-input bell slopes b > 0 (2 where not given, MATLAB genfis1's), one per MF."""
    if slopes is None:
        return [np.full(c.shape, 2.0) for c in c_list]
    if isinstance(slopes, np.ndarray) and slopes.ndim == 2:
        slopes = list(slopes)
    if len(slopes) != len(c_list):
        raise ControllerConfigError(f"slopes needs one entry per input ({len(c_list)}), got {len(slopes)}")
    s_list = [as_finite_vector(s, f"slopes[{i}]") for i, s in enumerate(slopes)]
    for i, (c, s) in enumerate(zip(c_list, s_list)):
        if s.shape != c.shape or np.any(s <= 0):
            raise ControllerConfigError(
                f"slopes[{i}] must be {c.size} values > 0 (one per centre), got {short_repr(s.tolist())}"
            )
    return s_list


def consequent_array(consequents: Any, n_rules: int, d: int) -> np.ndarray:
    """The (n_rules, d + 1) consequent matrix, zeros if None."""
    if n_rules > MAX_RULES:
        raise ControllerConfigError(
            f"the grid has {n_rules} rules (the product of the MF counts); at most {MAX_RULES} are supported"
        )
    if consequents is None:
        return np.zeros((n_rules, d + 1))
    try:
        cons = np.array(consequents, dtype=float)
    except (TypeError, ValueError):
        raise ControllerConfigError(
            f"consequents must be {n_rules} rows of {d + 1} numbers [p_1 .. p_d, s], got {short_repr(consequents)}"
        ) from None
    if cons.shape != (n_rules, d + 1):
        raise ControllerConfigError(
            f"consequents must have shape (n_rules, n_inputs + 1) = {(n_rules, d + 1)}, got {cons.shape}"
        )
    if not np.all(np.isfinite(cons)):
        raise ControllerConfigError("consequents must be finite numbers (no NaN or inf)")
    if np.any(np.abs(cons) > PARAMETER_LIMIT):
        row = int(np.flatnonzero(np.any(np.abs(cons) > PARAMETER_LIMIT, axis=1))[0])
        raise ControllerConfigError(
            f"consequents must be within +-{PARAMETER_LIMIT:g}, got {cons[row].tolist()} in rule {row}"
        )
    return cons


def check_input_range(bounds: Any, n_inputs: int) -> np.ndarray:
    """The range each input was trained on (universe of discourse): ``n_inputs`` finite [low, high] pairs, (n, 2)."""
    valid = f"one [low, high] pair per input ({n_inputs} pairs) of finite numbers with low <= high"
    try:
        arr = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise ControllerConfigError(f"input_range must be {valid}, got {short_repr(bounds)}") from None
    if arr.shape != (n_inputs, 2) or not np.all(np.isfinite(arr)) or np.any(arr[:, 0] > arr[:, 1]):
        raise ControllerConfigError(f"input_range must be {valid}, got {short_repr(bounds)}")
    return arr


def short_repr(value: Any) -> str:
    """repr of a value, cut to one readable line (for error messages)."""
    try:
        text = repr(value)
    except RecursionError:
        return f"<{type(value).__name__} nested too deeply to show>"
    return text if len(text) <= 80 else text[:77] + "..."


def rule_incidence(n_mfs: tuple[int, ...], offsets: np.ndarray) -> np.ndarray:
    """Incidence of MFs in rules, (M, R): a rule's log strength is the sum of its MFs' log memberships (Eq. 25)."""
    d, n_rules = len(n_mfs), math.prod(n_mfs)
    grid = np.indices(n_mfs).reshape(d, n_rules)
    incidence = np.zeros((int(np.sum(n_mfs)), n_rules))
    for i in range(d):
        incidence[offsets[i] + grid[i], np.arange(n_rules)] = 1.0
    return incidence


def initial_mfs(low: float, high: float, count: int, mf_type: str) -> tuple[np.ndarray, np.ndarray]:
    """Centres evenly over [low, high]; widths so neighbours cross at 0.5 (MATLAB genfis1)."""
    span = high - low
    if count == 1:
        centres = np.array([(low + high) / 2.0])
        spacing = span if span > 0 else 1.0
    else:
        centres = np.linspace(low, high, count)
        spacing = span / (count - 1) if span > 0 else 1.0
    half = spacing / 2.0
    # Gaussian: exp(-half^2 / (2 sigma^2)) = 0.5; bell with b = 2: |half / a| = 1.
    width = half / math.sqrt(2.0 * math.log(2.0)) if mf_type == "gaussian" else half
    return centres, np.full(count, width)
