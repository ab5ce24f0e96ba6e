"""Random sequences of reset / step / set_fidelity / learn / save-load on a chain and a learner.

Invariants after every operation: the learner's counts are the chain's, the counts add up to
the samples the sequence took, the cost is the counts times the chain's costs, no exception
other than the documented ones, and a save → load round trip predicts the same actions. The
default run tries a few dozen sequences; the slow run (``-m slow``) at least a thousand.
"""

from __future__ import annotations

import io
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mf_agents import GPQMFRL, RMaxMFRL

CHAIN = "mf_gym/ChainWalk3-v0"
PROBES = np.array([[0.0], [2.0], [4.0], [6.0], [9.0]], dtype=np.float32)

OPS = st.one_of(
    st.tuples(st.just("learn"), st.integers(0, 12), st.booleans()),
    st.tuples(st.just("step"), st.integers(0, 1)),
    st.tuples(st.just("set_fidelity"), st.integers(0, 2)),
    st.tuples(st.just("reset"), st.integers(0, 2)),
    st.tuples(st.just("save_load")),
    st.tuples(st.just("bad"), st.sampled_from(["level", "budget", "obs"])),
)


def _learner(kind: str, env: gym.Env) -> Any:
    if kind == "rmax":
        return RMaxMFRL(env, seed=0)
    return GPQMFRL(env, seed=0, q_init=50.0)


def _check(model: Any, env: gym.Env, expected: int) -> None:
    chain = env.unwrapped
    assert model.samples_per_fidelity.tolist() == chain.samples_per_fidelity.tolist()
    assert chain.total_samples == expected
    assert chain.total_cost == pytest.approx(float(chain.samples_per_fidelity @ chain.costs))


def _run(kind: str, ops: list[tuple[Any, ...]]) -> None:
    env = gym.make(CHAIN)
    model = _learner(kind, env)
    expected = 0
    started = False
    for op in ops:
        name = op[0]
        if name == "learn":
            model.learn(op[1], reset_num_timesteps=op[2])
            expected += op[1]
            started = True
            assert model.num_timesteps == expected
        elif name == "step":
            if not started:
                env.reset(seed=0)
                started = True
            _, _, term, trunc, _ = env.step(op[1])
            expected += 1
            if term or trunc:
                env.reset()
        elif name == "set_fidelity":
            if started:
                env.unwrapped.set_fidelity(op[1])
        elif name == "reset":
            env.reset(options={"fidelity": op[1]})
            started = True
        elif name == "save_load":
            buf = io.BytesIO()
            model.save(buf)
            buf.seek(0)
            env = gym.make(CHAIN)
            loaded = type(model).load(buf, env=env)
            assert np.array_equal(loaded.predict(PROBES)[0], model.predict(PROBES)[0])
            model, started = loaded, False
        elif name == "bad":
            with pytest.raises((ValueError, TypeError)):
                if op[1] == "level":
                    model.set_env(gym.make("mf_gym/ChainWalk-v0"))
                elif op[1] == "budget":
                    model.learn(-1)
                else:
                    model.predict(np.array([np.nan], dtype=np.float32))
        _check(model, env, expected)


@pytest.mark.parametrize("kind", ["gpq", "rmax"])
@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(ops=st.lists(OPS, max_size=8))
def test_random_sequences_keep_the_invariants(kind: str, ops: list[tuple[Any, ...]]) -> None:
    _run(kind, ops)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["gpq", "rmax"])
@settings(
    max_examples=600, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(ops=st.lists(OPS, max_size=12))
def test_many_random_sequences_keep_the_invariants(kind: str, ops: list[tuple[Any, ...]]) -> None:
    _run(kind, ops)
