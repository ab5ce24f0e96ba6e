"""GPQ-MFRL's flat keywords (``window=20``, ``prior_from_below=False``, ``hyperparameters=
"online"``, ...) as the parts they stand for.

``GPQMFRL(env, **options)`` accepts every keyword of the learner before it took its parts as
objects, so the command line (``--param prior_from_below=false``), the benchmark's parameter
tables and old scripts keep working: `parts_from_options` turns them into the ``q_function``,
``fitting`` and ``reward_scale`` objects and the learner is built from those. A keyword builds
exactly the part it names, with the part's own default for everything not given (the defaults
live in the parts, nowhere else). Mixing a part with the keywords that would build it, or a
keyword with a kind of Q function it does not apply to, is refused with the keyword named.

The keywords, by the part they build:

* ``q_function=LevelGPs(...)``: ``kernel``, ``prior_from_below``, ``known_targets``,
  ``action_scale``, ``reach_samples``, ``inducing_fraction``, ``refresh_every``, ``local_std``,
  ``max_inducing``, ``retrain_every``, ``factored``;
* ``q_function=CrossFidelityGPs(...)``: ``cross_fidelity=True`` with ``kernel``,
  ``delta_kernel``, ``rho``, ``action_scale``;
* ``q_function=FactoryQFunctions(factory)``: ``q_function=factory`` (a callable);
* ``fitting=KernelFitting(...)``: ``hyperparameters`` (its ``mode``), ``fit_samples``,
  ``fit_fidelity``, ``fit_every``;
* ``reward_scale=RewardScale(...)``: ``reward_range``, ``reward_probe``, ``q_init``,
  ``sigma_th``, ``sigma_sum_th``.

Example:
    >>> parts = parts_from_options({"prior_from_below": False, "hyperparameters": "online"})
    >>> parts["q_function"].prior_from_below, parts["fitting"].mode
    (False, 'online')
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import MISSING, fields
from typing import Any

from mf_agents.model_free.cross_fidelity import CrossFidelityGPs
from mf_agents.model_free.fitting import KernelFitting
from mf_agents.model_free.level_gps import LevelGPs
from mf_agents.model_free.q_functions import QFunctionKind
from mf_agents.model_free.scales import RewardScale

__all__ = [
    "OPTIONS",
    "options_from_archive",
    "parts_from_options",
    "resolve_parts",
    "with_options",
]

#: The flat keywords of one GP per level (`LevelGPs`' fields).
GP_OPTIONS = tuple(f.name for f in fields(LevelGPs))
#: The flat keywords of the cross-fidelity GP (`CrossFidelityGPs`' fields).
CROSS_OPTIONS = tuple(f.name for f in fields(CrossFidelityGPs))
#: The flat keywords of the fitting schedule, by `KernelFitting` field.
FIT_OPTIONS = {"hyperparameters": "mode", "fit_samples": "samples", "fit_fidelity": "fidelity"}
#: ``fit_every``: `KernelFitting`'s ``every``.
FIT_EVERY = ("fit_every", "every")
#: The flat keywords of the reward scale (`RewardScale`' fields).
SCALE_OPTIONS = ("reward_range", "reward_probe", "q_init", "sigma_th", "sigma_sum_th")
#: Every flat keyword `parts_from_options` takes.
OPTIONS = frozenset(
    {*GP_OPTIONS, *CROSS_OPTIONS, *FIT_OPTIONS, "fit_every", *SCALE_OPTIONS, "cross_fidelity"}
)


def parts_from_options(options: dict[str, Any], q_function: Any = None) -> dict[str, Any]:
    """The parts that the flat keywords ``options`` stand for.

    Args:
        options: Flat keywords, each of `OPTIONS` (others are refused).
        q_function: The ``q_function`` given beside them: ``None``, a factory (a callable
            without ``build``) or a kind of Q function.

    Returns:
        ``{"q_function": ..., "fitting": ..., "reward_scale": ...}``, each only where a keyword
        (or the factory) asked for it.

    Raises:
        ValueError: Naming the keyword, when one does not apply to the kind of Q function
            (e.g. ``delta_kernel`` without ``cross_fidelity``, ``inducing_fraction`` with it,
            GP options beside ``q_function``) or the fitting schedule is refused by it.
        TypeError: On a keyword that is none of `OPTIONS`.
    """
    unknown = sorted(set(options) - OPTIONS)
    if unknown:
        raise TypeError(f"GPQ-MFRL got unexpected keyword arguments: {', '.join(unknown)}")
    out: dict[str, Any] = {}
    given = dict(options)
    cross = bool(given.pop("cross_fidelity", False))
    fitting = {FIT_OPTIONS[k]: given.pop(k) for k in list(given) if k in FIT_OPTIONS}
    if "fit_every" in given:
        every = given.pop("fit_every")
        # the old learner: fit_every counted with "online" only, and 0 there meant the default
        if fitting.get("mode") == "online":
            fitting["every"] = every or None
        elif every is not None:
            KernelFitting(every=every)  # validated as before, then unused
    if fitting:
        out["fitting"] = KernelFitting(**fitting)
    scale = {k: given.pop(k) for k in SCALE_OPTIONS if k in given}
    if scale:
        out["reward_scale"] = RewardScale(**scale)
    if q_function is not None and not hasattr(q_function, "build"):  # a factory
        if cross or fitting.get("mode", "fixed") != "fixed":
            raise ValueError(
                "q_function replaces the GP: it takes neither cross_fidelity nor fitted "
                "hyperparameters"
            )
        from mf_agents.model_free.q_functions import FactoryQFunctions

        if given.get("kernel") is None:
            given.pop("kernel", None)
        _refuse(given, "with your own q_function (a factory)")
        out["q_function"] = FactoryQFunctions(q_function)
        return out
    if cross:
        if given.get("inducing_fraction") is not None:
            raise ValueError("cross_fidelity uses exact GPs: leave inducing_fraction=None")
        kind = {k: given.pop(k) for k in CROSS_OPTIONS if k in given}
        _refuse(given, "with cross_fidelity=True (the GPs of LevelGPs)")
        out["q_function"] = CrossFidelityGPs(**kind)
    else:
        if "delta_kernel" in given or "rho" in given:
            import numpy as np

            if given.get("delta_kernel") is not None or np.any(
                np.asarray(given.get("rho", 1.0)) != 1
            ):
                raise ValueError("delta_kernel and rho need cross_fidelity=True")
            given.pop("delta_kernel", None), given.pop("rho", None)
        if given:
            out["q_function"] = LevelGPs(**given)
    if "q_function" in out and q_function is not None:
        kind_keys = set(options) & {*GP_OPTIONS, *CROSS_OPTIONS, "cross_fidelity"}
        raise ValueError(
            f"q_function={type(q_function).__name__}(...) is given: pass "
            f"{', '.join(sorted(kind_keys))} to it, not to the learner"
        )
    return out


def resolve_parts(
    q_function: Any,
    fitting: KernelFitting | None,
    reward_scale: RewardScale | None,
    options: dict[str, Any],
) -> tuple[QFunctionKind, KernelFitting, RewardScale]:
    """GPQ-MFRL's three parts from its arguments and the flat keywords ``options``
    (`parts_from_options`; defaults: `LevelGPs`, fixed `KernelFitting`, `RewardScale`).

    Raises:
        ValueError: A part given beside the keywords that build it, or a fitted kernel for a
            kind without one.
        TypeError: A ``q_function`` that is neither a kind nor a callable, or a part of the
            wrong type.
    """
    if options or (q_function is not None and not isinstance(q_function, QFunctionKind)):
        if q_function is not None and not isinstance(q_function, QFunctionKind):
            if not callable(q_function):
                raise TypeError(
                    "q_function must be a kind of Q function (LevelGPs, CrossFidelityGPs, ...: "
                    f"see QFunctionKind) or a factory, got {type(q_function).__name__}"
                )
        built = parts_from_options(options, q_function)
        keys = {"fitting": {*FIT_OPTIONS, FIT_EVERY[0]}, "reward_scale": set(SCALE_OPTIONS)}
        for name, given in (("fitting", fitting), ("reward_scale", reward_scale)):
            if given is not None and name in built:
                clash = ", ".join(sorted(keys[name] & set(options)))
                raise ValueError(f"{name}={given!r} is given: pass {clash} to it, not the learner")
        q_function = built.get("q_function", q_function)
        fitting = built.get("fitting", fitting)
        reward_scale = built.get("reward_scale", reward_scale)
    kind = LevelGPs() if q_function is None else q_function
    fitting = KernelFitting() if fitting is None else fitting
    if not isinstance(fitting, KernelFitting):
        raise TypeError(f"fitting must be a KernelFitting, got {type(fitting).__name__}")
    reward_scale = RewardScale() if reward_scale is None else reward_scale
    if not isinstance(reward_scale, RewardScale):
        raise TypeError(f"reward_scale must be a RewardScale, got {type(reward_scale).__name__}")
    if fitting.mode != "fixed" and not kind.fits_kernel:
        raise ValueError(
            f"q_function={type(kind).__name__}(...) has no kernel to fit: it takes "
            f"fitting=KernelFitting('fixed'), not {fitting.mode!r}"
        )
    return kind, fitting, reward_scale


def options_from_archive(state: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    """The factory and the flat keywords an archive of GPQ-MFRL before its parts holds,
    popped from ``state`` (the learner's ``__dict__`` as loaded).

    Options newer than the archive take the behaviour it was saved with (``known_targets``
    off, ``local_std`` and ``reach_samples`` unset, ...); those its kind did not use are
    dropped.
    """
    scale_args = state.pop("scale_args")
    options: dict[str, Any] = {
        "kernel": scale_args["kernel"],
        "q_init": scale_args["q_init"],
        "sigma_th": scale_args["sigma_th"],
        "sigma_sum_th": scale_args["sigma_sum_th"],
        "known_targets": state.pop("known_targets", False),
        "local_std": state.pop("local_std", None),
        "max_inducing": state.pop("max_inducing", None),
        "retrain_every": state.pop("retrain_every", 1),
        "factored": state.pop("factored", False),
        "reach_samples": state.pop("reach_samples", None),
    }
    for name in OPTIONS - set(options):
        if name in state:
            options[name] = state.pop(name)
    factory = state.pop("q_function", None)
    state.pop("beta_arg", None)
    cross = bool(options.pop("cross_fidelity", False))
    if cross or factory is not None:  # the GP options were stored, unused
        for name in GP_OPTIONS:
            if name not in CROSS_OPTIONS or factory is not None:
                options.pop(name, None)
    if factory is not None:
        for name in CROSS_OPTIONS:
            options.pop(name, None)
    if not cross:
        options.pop("delta_kernel", None), options.pop("rho", None)
    else:
        options["cross_fidelity"] = True
    return factory, options


def _refuse(given: dict[str, Any], where: str) -> None:
    if given:
        raise ValueError(f"{', '.join(sorted(given))}: not used {where}")


def with_options(init: Callable[..., Any]) -> Callable[..., Any]:
    """``init`` with the flat keywords in its signature (keyword-only, after its own), so that
    ``inspect.signature`` lists what it takes: the command line's ``--param`` checks names
    and kinds against it. Each keyword has the default and annotation of the part's field it
    sets (``cross_fidelity``: ``bool``, ``False``); ``init`` itself is unchanged.
    """
    own = inspect.signature(init)
    fitting = dict(FIT_OPTIONS.items() | {FIT_EVERY})
    by_name: dict[str, inspect.Parameter] = {}
    for part, names in (
        (LevelGPs, {n: n for n in GP_OPTIONS}),
        (CrossFidelityGPs, {n: n for n in CROSS_OPTIONS}),
        (KernelFitting, fitting),
        (RewardScale, {n: n for n in SCALE_OPTIONS}),
    ):
        field_of = {f.name: f for f in fields(part)}
        for name, field_name in names.items():
            f = field_of[field_name]
            default = None if f.default is MISSING else f.default
            by_name.setdefault(
                name,
                inspect.Parameter(
                    name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=f.type
                ),
            )
    by_name["cross_fidelity"] = inspect.Parameter(
        "cross_fidelity", inspect.Parameter.KEYWORD_ONLY, default=False, annotation="bool"
    )
    params = list(own.parameters.values())
    tail = [p for p in params if p.kind is p.VAR_KEYWORD]
    head = [p for p in params if p.kind is not p.VAR_KEYWORD]
    extra = [by_name[n] for n in sorted(by_name) if n not in own.parameters]
    init.__signature__ = own.replace(parameters=[*head, *extra, *tail])  # type: ignore[attr-defined]
    return init
