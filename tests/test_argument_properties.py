"""Property: every registered learner and chain factory either works or refuses an argument
with a documented error (``ValueError`` or ``TypeError``, ``ChainError`` included) whose
message names it (issue 30).

Hypothesis draws one or two arguments and their values: a wrong kind (a string, ``None``, a
list, a bool), a non-finite number, a number outside the usual range, or a plain value. Then the
learner is built on a small chain and learns a few samples; a chain is made, reset and stepped.
Few examples and tiny budgets keep it in the default run (about 1 s a case).

Outside the property, on purpose:

* the range of a parameter that a learner passes on to an SB3 learner inside it (a baseline's
  DQN or PPO): its kind is ours to check (`check_keywords`), its range SB3's;
* the range of a registered chain factory's own parameters (``n_beams``, ``slip``): their kind
  is checked by ``gym.make`` (`check_factory_kwargs`), their range is the factory's;
* ``top_only`` of GP-VI and RMax, which refuse anything but ``True`` with "learns at the top
  level only" (named by what it means, not by the argument).
"""

from __future__ import annotations

import inspect
import math
import re
import warnings
from typing import Any

import gymnasium as gym
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mf_gym
from mf_agents.registry import learner
from mfrl_bench.registry import INNER_DEFAULTS, LEARNERS, _own_params, inner_learner

SETTINGS = settings(
    max_examples=5,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)

#: Values of the wrong kind for any argument, and numbers no argument should take.
WRONG_KIND = st.sampled_from(["x", "0.5", None, [1, "a"], True, {"a": 1}])
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
NUMBERS = st.one_of(st.integers(-2, 4), st.floats(-1.5, 2.5, allow_nan=False))
ANY_VALUE = st.one_of(WRONG_KIND, NON_FINITE, NUMBERS)
KIND_ONLY = st.one_of(WRONG_KIND, NON_FINITE)

#: Arguments outside the property (see the module).
SKIP = {"gpvi": {"top_only"}, "rmax": {"top_only"}}


def _names(keys: list[str], message: str) -> bool:
    return any(re.search(rf"\b{re.escape(k)}\b", message) for k in keys)


def _learner_case(name: str) -> tuple[str, type[Any], list[str], set[str]]:
    """The chain a learner runs on, its class, the arguments drawn and those that are its
    own (drawn with any value; the others, an SB3 learner's inside a baseline, by kind)."""
    spec = LEARNERS[name]
    box_only = "Discrete" not in learner(name).actions
    chain = "mf_gym/PendulumMF-v0" if box_only else "mf_gym/ChainWalk-v0"
    params = [p for p in spec.valid_params() if p != "learner" and p not in SKIP.get(name, ())]
    own = set(_own_params(spec.load(), follow=not spec.baseline)) - {"learner"}
    if spec.baseline:
        inner = str(spec.params_for(chain).get("learner", "gpq"))
        inner_cls = inner_learner(inner).load()
        if inner_cls.__module__.startswith("mf_agents."):
            own |= _own_params(inner_cls)
    return chain, spec.load(), sorted(params), own


@pytest.mark.parametrize("name", list(LEARNERS))
@SETTINGS
@given(data=st.data())
def test_every_learner_works_or_names_the_argument(name: str, data: st.DataObject) -> None:
    chain, cls, params, own = _learner_case(name)
    keys = data.draw(st.lists(st.sampled_from(params), min_size=1, max_size=2, unique=True))
    drawn = {k: data.draw(ANY_VALUE if k in own else KIND_ONLY, label=k) for k in keys}
    spec = LEARNERS[name]
    kwargs = {**spec.params_for(chain), **drawn}
    args: tuple[Any, ...] = (gym.make(chain),)
    if spec.baseline:
        inner = str(kwargs.pop("learner", "gpq"))
        args = (inner_learner(inner).load(), args[0])
        kwargs = {**INNER_DEFAULTS.get(inner, {}), **kwargs}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = cls(*args, seed=0, **kwargs)
            model.learn(8)
    except (ValueError, TypeError) as exc:
        assert _names(keys, str(exc)), f"{name} {drawn}: {type(exc).__name__}: {exc}"


def _factory(chain_id: str) -> Any:
    module, _, fn = gym.spec(chain_id).kwargs["factory"].partition(":")
    import importlib

    return getattr(importlib.import_module(module), fn)


#: What ``gym.make`` passes to every chain and its wrappers (ours: drawn with any value).
CHAIN_ARGS = ("costs", "initial_fidelity", "reward_range", "check_observations")
WRAPPER_ARGS = ("switching", "cost_penalty", "switch_penalty", "max_consecutive_switches")


@pytest.mark.parametrize("chain_id", mf_gym.CHAIN_IDS)
@SETTINGS
@given(data=st.data())
def test_every_chain_factory_works_or_names_the_keyword(chain_id: str, data: st.DataObject) -> None:
    params = inspect.signature(_factory(chain_id)).parameters
    own = [
        n
        for n, p in params.items()
        if p.kind is p.POSITIONAL_OR_KEYWORD and n not in ("render_mode", "suite_name")
    ]
    keys = data.draw(
        st.lists(
            st.sampled_from(own + list(CHAIN_ARGS + WRAPPER_ARGS)),
            min_size=1,
            max_size=2,
            unique=True,
        )
    )
    ours = set(CHAIN_ARGS + WRAPPER_ARGS)
    drawn: dict[str, Any] = {
        k: data.draw(ANY_VALUE if k in ours else KIND_ONLY, label=k) for k in keys
    }
    if "switching" in drawn and data.draw(st.booleans(), label="a valid switching"):
        drawn["switching"] = "agent"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = gym.make(chain_id, **drawn)
            env.reset(seed=0)
            env.step(env.action_space.sample())
            env.close()
    except (ValueError, TypeError) as exc:
        assert _names(keys, str(exc)), f"{chain_id} {drawn}: {type(exc).__name__}: {exc}"


LEVEL_KEYS = ["length", "masspole", "force_mag", "obs_noise", "frame_skip", "transition_noise"]


@SETTINGS
@given(
    levels=st.lists(
        st.dictionaries(st.sampled_from([*LEVEL_KEYS, "lenght"]), ANY_VALUE, max_size=2),
        min_size=2,
        max_size=3,
    ),
    costs=st.one_of(st.none(), st.lists(ANY_VALUE, min_size=2, max_size=3)),
)
def test_shifted_chain_works_or_names_the_level_argument(
    levels: list[dict[str, Any]], costs: list[Any] | None
) -> None:
    keys = [k for level in levels for k in level] + ["costs", "levels"]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            chain = mf_gym.shifted_chain("CartPole-v1", levels, costs=costs)
            chain.reset(seed=0)
            chain.set_fidelity(chain.n_fidelities - 1)
            chain.step(0)
    except (ValueError, TypeError) as exc:
        assert _names(keys, str(exc)), f"{levels} {costs}: {type(exc).__name__}: {exc}"
