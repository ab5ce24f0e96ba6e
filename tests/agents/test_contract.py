"""The contract every learner keeps, in the manner of SB3's test_save_load / test_deterministic.

Every learner × (ChainWalk, ChainWalk3, one physics chain where it applies): learn, predict on
one observation and on a batch, the chain as the only sample counter through learn / save / load
/ learn again, save → load in a **fresh process** with identical actions, seeded determinism
across processes, a callback that stops learning, the logger's keys, and a chain with another
number of levels refused. The learners and their settings are in ``contract_learners.py``.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import contract_learners as cl
import gymnasium as gym
import numpy as np
import pytest
from contract_learners import CASES, build, chain_of, counts, split
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from threadpoolctl import threadpool_limits

STEPS = 120
#: The fresh-process check's budget: every learner trains within it (DQN from step 20, PPO after
#: a 32-step rollout, the GP learners from their first samples).
FRESH_STEPS = 60
HERE = Path(__file__).parent
ROOT = HERE.parent.parent
#: The analytic chains run in the default suite; the physics chains in the slow one.
FAST: list[Any] = [c for c in CASES if "ChainWalk" in c and cl.MIXED_CHAIN not in c]
PHYSICS: list[Any] = [
    pytest.param(c, marks=pytest.mark.slow) for c in CASES if "ChainWalk" not in c
]
#: The chain whose levels see differently: GP-VI-MFRL in the default suite, the rest slow.
MIXED_CASES = [c for c in CASES if cl.MIXED_CHAIN in c]
MIXED: list[Any] = [
    pytest.param(c, marks=[] if c.startswith("gpvi-mfrl@") else [pytest.mark.slow])
    for c in MIXED_CASES
]


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    with threadpool_limits(1):
        yield


def _is_mf(model: Any) -> bool:
    from mf_agents.common import MultiFidelityAlgorithm

    return isinstance(model, MultiFidelityAlgorithm)


def _own_count(model: Any) -> int:
    """What ``num_timesteps`` must equal: all samples for the multi-fidelity learners and
    agent switching, top-level samples for Direct / Frozen / Transferred."""
    from mf_agents.baselines import SingleFidelityBaseline

    spf = chain_of(model).samples_per_fidelity
    return int(spf[-1]) if isinstance(model, SingleFidelityBaseline) else int(spf.sum())


def _check_counts(model: Any) -> None:
    chain = chain_of(model)
    assert np.array_equal(model.samples_per_fidelity, chain.samples_per_fidelity)
    assert model.num_timesteps == _own_count(model)
    assert chain.total_cost == pytest.approx(float(chain.samples_per_fidelity @ chain.costs))


def _run_script(*args: str) -> Any:
    done = subprocess.run(
        [sys.executable, str(HERE / "contract_learners.py"), *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------- learn, predict, count
@pytest.mark.parametrize("case", FAST + MIXED + PHYSICS)
def test_learn_predict_and_one_counter(case: str, tmp_path: Path) -> None:
    model = build(case, seed=0).learn(STEPS)
    _check_counts(model)
    first = counts(model)
    assert _own_count(model) == STEPS

    obs = cl.learner_observations(case, model)
    batch, _ = model.predict(obs, deterministic=True)
    single, _ = model.predict(obs[0], deterministic=True)
    assert np.shape(batch)[0] == len(obs)
    assert np.array_equal(np.asarray(single), np.asarray(batch)[0])

    # learn twice: the count goes on whether or not num_timesteps is "reset"
    model.learn(30, reset_num_timesteps=False)
    _check_counts(model)
    model.learn(30)
    _check_counts(model)
    after = counts(model)
    assert sum(after) > sum(first)
    if _is_mf(model):
        assert sum(after) == sum(first) + 60

    # the archive holds the counts; a fresh chain takes them over on load
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = cl.learner_class(case).load(path, env=gym.make(split(case)[1]))
    assert counts(loaded) == after
    _check_counts(loaded)
    loaded.learn(20, reset_num_timesteps=False)
    _check_counts(loaded)
    assert sum(counts(loaded)) > sum(after)


# ---------------------------------------------------------------------- fresh processes
@pytest.mark.parametrize(
    "cases",
    [
        pytest.param([c for c in FAST if "ChainWalk-v0" in c], id="analytic"),
        # the same learners on ChainWalk3: the same save / load and seeding code (in this
        # process test_learn_predict_and_one_counter saves and loads them on three levels)
        pytest.param(
            [c for c in FAST if "ChainWalk-v0" not in c], id="analytic3", marks=pytest.mark.slow
        ),
        pytest.param(MIXED_CASES, id="mixed", marks=pytest.mark.slow),
    ],
)
def test_a_fresh_process_loads_the_same_actions_and_learns_the_same(
    cases: list[str], tmp_path: Path
) -> None:
    """In one fresh process (one interpreter start, one learning pass here): every learner
    saved here and loaded there acts the same, and seeded learning there gives the same
    actions and counts as here."""
    here = []
    for i, case in enumerate(cases):
        model = build(case, seed=0).learn(FRESH_STEPS)
        model.save(tmp_path / f"{i}.zip")
        here.append({"actions": cl.actions(case, model), "counts": counts(model)})
    there = _run_script("load-and-learn", str(tmp_path), str(FRESH_STEPS), *cases)
    assert there["load"] == here, "save -> load in a fresh process"
    assert there["learn"] == here, "seeded learning in another process"


# ---------------------------------------------------------------------- callbacks and logger
class _StopAfter(BaseCallback):
    def __init__(self, n: int) -> None:
        super().__init__()
        self.n, self.calls = n, 0

    def _on_step(self) -> bool:
        self.calls += 1
        return self.calls < self.n


@pytest.mark.parametrize("case", FAST)
def test_a_callback_returning_false_stops_learning(case: str) -> None:
    model = build(case, seed=0)
    stop = _StopAfter(25)
    model.learn(2000, callback=stop)
    assert stop.calls == 25
    # SB3 algorithms stop within one rollout; n_steps is 32 in these settings
    assert sum(counts(model)) <= 25 + 32 + 40


@pytest.mark.parametrize("case", FAST)
def test_logger_keys(case: str, tmp_path: Path) -> None:
    model = build(case, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(300, log_interval=1)
    with (tmp_path / "progress.csv").open() as f:
        keys = set(next(csv.reader(f)))
    sections = {key.split("/")[0] for key in keys}
    assert {"fidelity", "rollout", "time"} <= sections, sorted(keys)
    assert "train" in sections, sorted(keys)
    n_levels = len(chain_of(model).samples_per_fidelity)
    assert {f"fidelity/samples_{k}" for k in range(n_levels)} <= keys


# ---------------------------------------------------------------------- chains that do not fit
@pytest.mark.parametrize("case", [c for c in FAST if "ChainWalk-v0" in c])
def test_a_chain_with_another_number_of_levels_is_refused(case: str, tmp_path: Path) -> None:
    model = build(case, seed=0).learn(20)
    other = gym.make("mf_gym/ChainWalk3-v0")
    if hasattr(model, "set_env") and _is_mf(model):
        with pytest.raises(ValueError, match="levels"):
            model.set_env(other)
        _check_counts(model)  # the refused chain changed nothing
    model.save(tmp_path / "m.zip")
    with pytest.raises(ValueError, match="levels"):
        cl.learner_class(case).load(tmp_path / "m.zip", env=other)


def test_loading_another_learners_archive_names_the_class(tmp_path: Path) -> None:
    from mf_agents import GPQMFRL, GPVIMFRL

    GPVIMFRL(gym.make("mf_gym/ChainWalk-v0"), seed=0).learn(10).save(tmp_path / "m.zip")
    with pytest.raises(TypeError, match="saved by GPVIMFRL"):
        GPQMFRL.load(tmp_path / "m.zip")


# ---------------------------------------------------------------------- collaborators passed in
class _StayLow:
    """A switching rule of the user's own: never leaves level 0, and counts its calls."""

    def __init__(self) -> None:
        self.history: list[Any] = []
        self.calls = 0

    def before_action(self, level: int, std_here: float, std_below: float | None) -> int | None:
        self.calls += 1
        return None

    def after_action(self, level: int, std_executed: float) -> int | None:
        return None

    def record(self, step: int, from_level: int, to_level: int, reason: str) -> None:
        self.history.append((step, from_level, to_level, reason))

    def arrive(self) -> None:
        pass


class _CountingModel:
    """A transition model of the user's own: RMax's table, counting what it absorbs."""

    def __init__(self, level: int, grid: Any, n_actions: int) -> None:
        from mf_agents.model_based.models import TabularTransitionModel

        self.level, self.added = level, 0
        self._table = TabularTransitionModel(grid, n_actions, m=1)

    @property
    def n(self) -> int:
        return self._table.n

    def add(self, state: Any, action: int, next_state: Any) -> None:
        self.added += 1
        self._table.add(state, action, next_state)

    def probabilities(self) -> Any:
        return self._table.probabilities()

    def std(self) -> Any:
        return self._table.std()

    def state_dict(self) -> dict[str, Any]:
        return self._table.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._table.load_state_dict(state)


def test_gpvi_mfrl_takes_the_users_switching_rule_and_transition_model() -> None:
    from mf_agents import GPVIMFRL

    rule = _StayLow()
    model = GPVIMFRL(
        gym.make("mf_gym/ChainWalk-v0"),
        switching_rule=rule,
        transition_model=_CountingModel,
        seed=0,
    ).learn(60)
    assert counts(model) == [60, 0], "the rule never goes up, so every sample is at level 0"
    used = model._switching
    assert isinstance(used, _StayLow) and used.calls >= 60 and rule.calls == 0, "a copy is used"
    assert all(isinstance(m, _CountingModel) for m in model.models.values())
    assert model.models[0].added == 60 and model.models[1].added == 0


def test_a_transition_model_without_the_protocol_is_refused() -> None:
    from mf_agents import GPVIMFRL

    with pytest.raises(TypeError, match="TransitionModel"):
        GPVIMFRL(gym.make("mf_gym/ChainWalk-v0"), transition_model=lambda *a: object())
