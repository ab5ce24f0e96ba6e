"""One check per kind of value a learner takes, each naming the argument in its error.

Learner constructors, ``learn`` and ``predict`` call these instead of scattering ``if`` tests:
a NaN threshold or a window of 2.7 is refused at the door rather than truncated or carried into
a planner that fails thirty samples later.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["check_finite", "check_integer", "check_integers", "check_observation"]


def check_finite(
    name: str,
    value: Any,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    strict: bool = False,
) -> float:
    """``value`` as a finite float within ``[minimum, maximum]`` (open ends with ``strict``).

    Raises:
        ValueError: When ``value`` is not a real number, is NaN or infinite, or lies outside
            the bounds; the message names ``name`` and the value.

    Example:
        >>> check_finite("sigma_th", 0.5, minimum=0.0)
        0.5
        >>> check_finite("sigma_th", float("nan"))
        Traceback (most recent call last):
        ...
        ValueError: sigma_th must be a finite number, got nan
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    x = float(value)
    if not np.isfinite(x):
        raise ValueError(f"{name} must be a finite number, got {x}")
    if minimum is not None and (x < minimum or (strict and x == minimum)):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {minimum}, got {x}")
    if maximum is not None and (x > maximum or (strict and x == maximum)):
        raise ValueError(f"{name} must be {'<' if strict else '<='} {maximum}, got {x}")
    return x


def check_integer(name: str, value: Any, *, minimum: int | None = None) -> int:
    """``value`` as an int: Python and numpy integers, or floats with no fractional part.

    Raises:
        ValueError: On a bool, a fractional or non-finite number, a non-number or a value
            below ``minimum``; the message names ``name`` and the value.

    Example:
        >>> check_integer("window", 5, minimum=1)
        5
        >>> check_integer("window", 2.7)
        Traceback (most recent call last):
        ...
        ValueError: window must be a whole number, got 2.7
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a whole number, got {value!r}")
    if isinstance(value, numbers.Integral):
        n = int(value)
    else:
        x = float(value)
        if not np.isfinite(x) or x != int(x):
            raise ValueError(f"{name} must be a whole number, got {value!r}")
        n = int(x)
    if minimum is not None and n < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {n}")
    return n


def check_integers(name: str, value: Any, *, minimum: int | None = None) -> list[int]:
    """``value`` as a list of ints, each as `check_integer` takes it (``net_arch=(64, 64)``).

    Raises:
        ValueError: When ``value`` is not a sequence (one int, a string, a dict) or an entry is
            not a whole number ``>= minimum``; the message names ``name`` (and the entry).

    Example:
        >>> check_integers("net_arch", (64, 64), minimum=1)
        [64, 64]
        >>> check_integers("net_arch", 64)
        Traceback (most recent call last):
        ...
        ValueError: net_arch must be a list of whole numbers, e.g. [64, 64], got 64
    """
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence | np.ndarray):
        raise ValueError(f"{name} must be a list of whole numbers, e.g. [64, 64], got {value!r}")
    return [check_integer(f"{name}[{i}]", v, minimum=minimum) for i, v in enumerate(value)]


def check_observation(name: str, obs: Any) -> None:
    """Refuse an observation holding NaN or infinite values (a learner would act on garbage).

    Raises:
        ValueError: Naming ``name`` and the observation.
    """
    arr = np.asarray(obs)
    if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} holds NaN or infinite values: {arr.tolist()}")
