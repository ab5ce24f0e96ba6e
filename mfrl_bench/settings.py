"""The benchmark's settings as data: the YAML files under ``mfrl_bench/hyperparams/``.

In rl-baselines3-zoo's style, the learners' settings of each experiment are data files shipped
with the package (read with :mod:`importlib.resources`, so they are found in an installed wheel
as in a checkout), not Python dicts: ``hyperparams/inner.yml`` (the learners inside a baseline),
``deep.yml`` (the deep family), ``gpvi.yml`` (GP-VI-MFRL's named option sets),
``cross_fidelity.yml`` and ``random_chains.yml``; and the budgets per chain of the experiments
that have a table of them (``deep_budgets.yml``, ``reward_budgets.yml``, ``suite_budgets.yml``).
A module reads its file once, at import.
"""

from __future__ import annotations

import copy
import functools
from importlib import resources
from typing import Any, TypeVar

import yaml

__all__ = ["available", "budgets", "hyperparams"]

#: The folder of the settings files, inside the package.
FOLDER = "hyperparams"
SUFFIX = ".yml"

T = TypeVar("T")


def available() -> list[str]:
    """The names of the settings files (without ``.yml``), sorted.

    Example:
        >>> "deep" in available()
        True
    """
    folder = resources.files("mfrl_bench").joinpath(FOLDER)
    return sorted(f.name.removesuffix(SUFFIX) for f in folder.iterdir() if f.name.endswith(SUFFIX))


@functools.cache
def _read(name: str) -> dict[str, Any]:
    if name not in available():
        raise KeyError(f"no settings file {name!r}; choose from: {', '.join(available())}")
    text = resources.files("mfrl_bench").joinpath(FOLDER, name + SUFFIX).read_text("utf-8")
    data = yaml.safe_load(text)
    if not isinstance(data, dict) or not all(isinstance(k, str) for k in data):
        raise ValueError(f"{FOLDER}/{name}{SUFFIX} must map names to settings")
    return data


def hyperparams(name: str) -> dict[str, Any]:
    """The settings in ``hyperparams/NAME.yml``: a fresh copy (the caller may change it).

    Raises:
        KeyError: For a name without a file (the message lists the files).
        ValueError: When the file is not a mapping from names to settings.

    Example:
        >>> hyperparams("inner")["dqn"]["learning_starts"]
        50
    """
    return copy.deepcopy(_read(name))


def budgets(name: str, section: str, cls: type[T]) -> dict[str, T]:
    """The ``section`` of ``hyperparams/NAME.yml``: chain id → ``cls(**fields)`` (YAML lists as
    tuples), e.g. a budgets dataclass.

    Raises:
        KeyError: For a file or section that is not there (the message lists what is).
        ValueError: For an entry that ``cls`` does not take (the message names file, section
            and entry).

    Example:
        >>> from dataclasses import dataclass
        >>> @dataclass
        ... class B:
        ...     real: int
        ...     families: tuple[str, ...] = ()
        >>> budgets("reward_budgets", "full", B)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: hyperparams/reward_budgets.yml, full, mf_gym/LaserNav-v0: ...'gp_real'
    """
    data = hyperparams(name)
    if section not in data:
        raise KeyError(f"{name}{SUFFIX} has no section {section!r}; choose from: {', '.join(data)}")
    out: dict[str, T] = {}
    for key, fields in data[section].items():
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
        try:
            out[key] = cls(**values)
        except TypeError as exc:
            raise ValueError(f"{FOLDER}/{name}{SUFFIX}, {section}, {key}: {exc}") from None
    return out
