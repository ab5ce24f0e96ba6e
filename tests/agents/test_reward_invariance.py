"""Multiplying every reward of a chain by ``c > 0`` leaves every learner's decisions unchanged.

A chain whose rewards (and the ``reward_fn`` the planners tabulate, and the declared
``reward_range``) are ``c`` times larger is the same problem in other units: a learner whose
defaults are all relative to the chain's reward scale takes the same (level, action) decisions
on both, sample for sample, from the same seed. Each test runs a learner on PondWalk
(`own_chain`, rewards -1 / -10 / 0) and on PondWalk × c for c = 10 and 0.1 and compares the
sequences of (level, action) decisions the chain saw.

What was in reward units and is no longer (issue #26, item 3): the model-based planners'
absolute value-iteration tolerance ``tol = 1e-3`` (now the largest ``|R|`` / 1e5: GridNav's
1e-3), their tie-break ``q >= q.max() - 1e-9`` and GP-VI-MFRL's doubt margin ``1e-6 · max(1,
|v_max|)``; GPQ's tie-break, and `QScale`'s span for a constant reward (a probe that met only
the step cost), which was floored at a reward of 1. Before the fix GP-VI-MFRL's decisions on
PondWalk × 10 parted from PondWalk's at sample 87 (× 0.1: 167), GP-VI's at 33 (56), the paper
variant's (× 0.1) at 161.

The deep learners train their networks on rewards divided by the Q span of the chain's reward
range (`mf_agents.deep.base`), so their inputs, targets and SB3-style updates are the same
numbers at any c (exactly here: PondWalk's rewards over its span round to the same float32),
and their thresholds come from the ensemble's spread in Q units: their decisions are invariant
too, which the slow tests check. SB3's own learners are not: ``Direct(DQN)`` trains DQN's
Huber loss on the raw rewards, and its decisions on PondWalk × 10 part from PondWalk's within
200 samples (measured, not asserted); ``Direct(GPQ)`` is invariant.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import own_chain
import pytest
from own_chain import GOAL, POND_CENTRE, POND_RADIUS
from own_chain import make_pond_chain as _make_pond_chain
from own_chain_continuous import make_pond_chain_continuous

from mf_agents.model_based import GPVI, GPVIMFRL, RMax, RMaxMFRL
from mf_agents.model_based.gpvi import PAPER_ALGORITHM
from mf_agents.model_free import GPQ, GPQMFRL
from mf_agents.model_free.scales import QScale
from mf_gym import MultiFidelityEnv

Decisions = list[tuple[int, Any]]


class ScaledReward(gym.Wrapper):  # type: ignore[type-arg]
    """A level whose every reward is ``c`` times the wrapped level's (placeable as it is)."""

    def __init__(self, env: gym.Env, c: float) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        self.c = float(c)

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, self.c * float(reward), terminated, truncated, info

    def get_state(self) -> Any:
        return self.env.get_state()  # type: ignore[attr-defined]


def scaled_reward_fn(fn: Callable[..., Any] | None, c: float) -> Callable[..., Any] | None:
    """``c · fn``, batched where ``fn`` is and with its ``next_state_only`` flag."""
    if fn is None:
        return None

    def scaled(s: Any, a: Any, s_next: Any) -> Any:
        r = fn(s, a, s_next)
        return c * np.asarray(r, dtype=np.float64) if np.ndim(r) else c * float(r)

    if getattr(fn, "next_state_only", False) is True:
        scaled.next_state_only = True  # type: ignore[attr-defined]
    return scaled


def scaled_chain(chain: MultiFidelityEnv, c: float, declared: bool = True) -> MultiFidelityEnv:
    """``chain`` with every reward × ``c``: the levels' rewards, ``reward_fn`` and
    ``reward_range`` (``declared=False``: no range, so the learners estimate it)."""
    rr = chain.reward_range
    out = MultiFidelityEnv(
        [ScaledReward(env, c) for env in chain.envs],
        state_maps=chain.state_maps,
        costs=chain.costs,
        initial_fidelity=chain.initial_fidelity,
        reward_fn=scaled_reward_fn(chain.reward_fn, c),
        terminal_fn=chain.terminal_fn,
        grid=chain.grid,
        reward_range=None if rr is None else (c * rr[0], c * rr[1]),
    )
    if not declared:
        out.reward_range = None
    return out


def decisions(
    learner: Callable[[MultiFidelityEnv], Any], chain: MultiFidelityEnv, n: int
) -> Decisions:
    """The (level, action) of every sample ``learner(chain).learn(n)`` takes."""
    log: Decisions = []
    step = chain.step

    def recording(action: Any) -> Any:
        log.append((int(chain.fidelity), np.asarray(action).tolist()))
        return step(action)

    chain.step = recording  # type: ignore[method-assign]
    learner(chain).learn(n)
    return log


def first_difference(a: Decisions, b: Decisions) -> int | None:
    """The first sample where the two sequences differ (``None``: identical)."""
    for i, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return i
    return None if len(a) == len(b) else min(len(a), len(b))


def pond_reward(s: Any, a: Any, s_next: Any) -> Any:
    """`own_chain.pond_reward` on one transition or on a batch (rows of ``s_next``): the
    planners then tabulate the reward in one call instead of 40 000."""
    x, y = np.asarray(s_next, dtype=np.float64).T
    r = np.where(np.hypot(x - POND_CENTRE[0], y - POND_CENTRE[1]) < POND_RADIUS, -10.0, -1.0)
    r = np.where((x >= GOAL) & (y >= GOAL), 0.0, r)
    return r if r.ndim else float(r)


def make_pond_chain(n_levels: int = 2) -> MultiFidelityEnv:
    """PondWalk (`own_chain.make_pond_chain`) with the batched `pond_reward`."""
    chain = _make_pond_chain(n_levels)
    chain.reward_fn = pond_reward
    return chain


def _mfdqn(env: MultiFidelityEnv) -> Any:
    from mf_agents.deep import MFDQN

    return MFDQN(env, seed=0, learning_starts=50)


def _mfsac(env: MultiFidelityEnv) -> Any:
    from mf_agents.deep import MFSAC

    return MFSAC(env, seed=0, learning_starts=50)


def _direct_gpq(env: MultiFidelityEnv) -> Any:
    from mf_agents.baselines import Direct

    return Direct(GPQ, env, seed=0)


def _seeded(cls: Any, **options: Any) -> Callable[[MultiFidelityEnv], Any]:
    return functools.partial(cls, seed=0, **options)


slow = pytest.mark.slow
#: name: (the learner on a chain, the chain, samples, declared range, marks). The fast cases
#: are sized to catch what the fix removed (the first differences above) in a second or two.
CASES: dict[str, tuple[Callable[..., Any], Callable[[int], MultiFidelityEnv], int, bool, Any]] = {
    "gpvi-mfrl": (_seeded(GPVIMFRL), make_pond_chain, 100, True, ()),
    "gpvi": (_seeded(GPVI), make_pond_chain, 80, True, ()),
    "gpvi-mfrl-paper": (_seeded(GPVIMFRL, **PAPER_ALGORITHM), make_pond_chain, 200, True, ()),
    "rmax-mfrl": (_seeded(RMaxMFRL), make_pond_chain, 100, True, ()),
    "rmax": (_seeded(RMax), make_pond_chain, 100, True, ()),
    "gpvi-mfrl-long": (_seeded(GPVIMFRL), make_pond_chain, 300, True, slow),
    "gpvi-long": (_seeded(GPVI), make_pond_chain, 300, True, slow),
    "gpvi-paper-long": (_seeded(GPVI, **PAPER_ALGORITHM), make_pond_chain, 300, True, slow),
    "gpvi-mfrl-cross-fidelity": (
        _seeded(GPVIMFRL, cross_fidelity=True),
        make_pond_chain,
        300,
        True,
        slow,
    ),
    "rmax-mfrl-long": (_seeded(RMaxMFRL), make_pond_chain, 300, True, slow),
    "gpq-mfrl": (_seeded(GPQMFRL), make_pond_chain, 300, True, slow),
    "gpq": (_seeded(GPQ), make_pond_chain, 300, True, slow),
    "gpq-mfrl-probed": (_seeded(GPQMFRL), make_pond_chain, 300, False, slow),
    "gpq-probed": (_seeded(GPQ), make_pond_chain, 300, False, slow),
    "gpq-mfrl-paper": (
        _seeded(GPQMFRL, prior_from_below=False, known_targets=False),
        make_pond_chain,
        300,
        True,
        slow,
    ),
    "gpq-mfrl-cross-fidelity": (
        _seeded(GPQMFRL, cross_fidelity=True),
        make_pond_chain,
        300,
        True,
        slow,
    ),
    "direct-gpq": (_direct_gpq, make_pond_chain, 300, True, slow),
    "mf-dqn": (_mfdqn, make_pond_chain, 300, True, slow),
    "mf-dqn-probed": (_mfdqn, make_pond_chain, 300, False, slow),
    "mf-sac": (_mfsac, make_pond_chain_continuous, 150, True, slow),
}


@functools.cache
def _decisions_at(name: str, c: float) -> Decisions:
    learner, chain, n, declared, _ = CASES[name]
    return decisions(learner, scaled_chain(chain(2), c, declared), n)


@pytest.mark.parametrize("c", [10.0, 0.1])
@pytest.mark.parametrize(
    "name", [pytest.param(name, marks=case[4]) for name, case in CASES.items()]
)
def test_decisions_do_not_depend_on_the_reward_scale(name: str, c: float) -> None:
    base, scaled = _decisions_at(name, 1.0), _decisions_at(name, c)
    assert len(base) >= CASES[name][2]
    assert first_difference(base, scaled) is None, (
        f"{name}: rewards x {c} change the decisions from sample {first_difference(base, scaled)}"
    )


def test_the_planner_tolerance_and_tie_break_are_in_reward_units() -> None:
    chain = make_pond_chain(2)
    assert [pond_reward(None, 0, c) for c in chain.grid.centers()] == pytest.approx(
        [own_chain.pond_reward(None, 0, c) for c in chain.grid.centers()]
    )
    learners = [GPVIMFRL(scaled_chain(chain, c), seed=0) for c in (1.0, 10.0)]
    assert learners[0].reward_scale == 10.0
    assert learners[1].reward_scale == 100.0
    assert learners[1].planner.tol == pytest.approx(10 * learners[0].planner.tol)
    assert learners[0].planner.tol == 1e-4
    # values closer than the reward scale / 1e11 tie (a deterministic tie goes to the first)
    for c in (1.0, 10.0, 0.1):
        model = GPVIMFRL(scaled_chain(chain, c), seed=0)
        assert model._argmax(np.array([-5e-11 * c, 0.0]), deterministic=True) == 0
        assert model._argmax(np.array([-5e-10 * c, 0.0]), deterministic=True) == 1


def test_gridnav_keeps_its_planner_tolerance() -> None:
    """GridNav's largest |reward| is 100: its tolerance is the old absolute 1e-3, to the bit."""
    model = GPVIMFRL(gym.make("mf_gym/GridNav-v0"), seed=0)
    assert model.reward_scale == 100.0
    assert model.planner.tol == 1e-3


@pytest.mark.parametrize("r", [-1.0, -0.1, 2.5, 0.0])
def test_qscale_of_a_constant_reward_scales_with_it(r: float) -> None:
    """A probe that met only the step cost gets a span proportional to it (it was floored at
    the span of a reward of 1, so a step cost of -0.1 got the thresholds of -1)."""
    for c in (10.0, 0.1):
        expected = QScale(r, r, 0.9).span * (c if r else 1.0)
        assert QScale(c * r, c * r, 0.9).span == pytest.approx(expected, rel=1e-12)
    assert QScale(-0.1, -0.1, 0.9).span == pytest.approx(0.1 / 0.1)
