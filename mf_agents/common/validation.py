"""One check per kind of value a learner takes, each naming the argument in its error.

Learner constructors, ``learn`` and ``predict`` call these instead of scattering ``if`` tests:
a NaN threshold or a window of 2.7 is refused at the door rather than truncated or carried into
a planner that fails thirty samples later.
"""

from __future__ import annotations

import inspect
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "check_finite",
    "check_integer",
    "check_integers",
    "check_keywords",
    "check_observation",
]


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


def _kind(annotation: Any) -> str | None:
    """The kind a parameter's annotation asks for, when it is a simple one (``None``: other)."""
    text = annotation if isinstance(annotation, str) else str(annotation)
    text = text.replace("<class '", "").replace("'>", "").replace(" ", "")
    simple = {"int": "int", "float": "float", "bool": "bool"}
    if text in simple:
        return simple[text]
    if text.startswith("float|") and "Callable" in text:
        return "float-or-schedule" + ("-or-none" if text.endswith("|None") else "")
    if text.startswith("dict[") and text.endswith("|None"):
        return "dict-or-none"
    return None


def check_keywords(target: Callable[..., Any], kwargs: Mapping[str, Any], who: str) -> None:
    """Check keyword arguments for ``target`` (an SB3 class's ``__init__``, say) against the
    kinds its annotations name, before it fails on them deep inside: ``int`` takes a whole
    number, ``float`` a finite number, ``bool`` a bool, ``float | Callable`` (SB3's schedules)
    a finite number or a callable, ``dict | None`` (``policy_kwargs``) a dict or ``None``.
    Parameters with other annotations, and ranges, are ``target``'s to check.

    Raises:
        ValueError: Naming ``who``, the keyword, its kind and the value.

    Example:
        >>> from stable_baselines3 import DQN
        >>> check_keywords(DQN.__init__, {"buffer_size": 1000, "gamma": 0.9}, "DQN")
        >>> check_keywords(DQN.__init__, {"buffer_size": "1e6"}, "DQN")
        Traceback (most recent call last):
        ...
        ValueError: DQN: buffer_size must be a whole number, got str '1e6'
    """
    params = inspect.signature(target).parameters
    for key, value in kwargs.items():
        p = params.get(key)
        kind = None if p is None else _kind(p.annotation)
        if kind is None:
            continue
        number = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
        finite = number and bool(np.isfinite(float(value)))
        if kind == "bool":
            ok, what = isinstance(value, bool | np.bool_), "True or False"
        elif kind == "int":
            ok, what = finite and float(value).is_integer(), "a whole number"
        elif kind == "float":
            ok, what = finite, "a finite number"
        elif kind.startswith("float-or-schedule"):
            none = kind.endswith("-or-none") and value is None
            ok, what = finite or callable(value) or none, "a finite number or a schedule"
        else:
            ok, what = value is None or isinstance(value, Mapping), "a dict or None"
        if not ok:
            raise ValueError(f"{who}: {key} must be {what}, got {type(value).__name__} {value!r}")
