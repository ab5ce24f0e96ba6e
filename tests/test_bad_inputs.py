"""Bad input to the learners ends in a clear error naming the culprit, or in the right behaviour.

Each case is a defect found from outside (issue 14) or one added beside it; the chain's and the
agent-switching wrapper's own cases are in ``test_core.py``, ``test_wrappers.py`` and
``agents/test_agent_switching.py``; the CLI's in ``experiments/test_cli_errors.py``; the deep
learners' in ``agents/test_mf_deep.py``; the property over every registered learner and chain
factory in ``test_argument_properties.py``. ``docs/bad-input.md`` lists the classes of input
covered and where each is tested (here: learners' values, vector envs, archives given to
``load``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from mf_agents import GPQ, GPQMFRL, GPVI, GPVIMFRL, RMax, RMaxMFRL
from mf_agents.baselines import Direct
from mf_gym import Grid, MultiFidelityEnv

CHAIN = "mf_gym/ChainWalk-v0"


def chain() -> gym.Env:
    return gym.make(CHAIN)


# ---------------------------------------------------------------------- constructor values
@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (GPVIMFRL, {"sigma_th": float("nan")}, "sigma_th must be a finite number"),
        (GPVIMFRL, {"sigma_sum_th": float("inf")}, "sigma_sum_th must be a finite number"),
        (GPVIMFRL, {"window": 2.7}, "window must be a whole number"),
        (GPVIMFRL, {"window": True}, "window must be a whole number"),
        (GPVIMFRL, {"gamma": float("nan")}, "gamma must be a finite number"),
        (GPVIMFRL, {"v_max": float("nan")}, "v_max must be a finite number"),
        (GPVIMFRL, {"beta": float("nan")}, "beta must be finite"),
        (GPVIMFRL, {"convergence_tol": -0.1}, "convergence_tol must be >= 0"),
        (GPVIMFRL, {"check_every": 0}, "check_every must be >= 1"),
        (GPVIMFRL, {"cost_exponent": float("nan")}, "cost_exponent must be a finite number"),
        (GPVI, {"top_only": False}, "top level only"),
        (RMaxMFRL, {"m": 1.5}, "m must be a whole number"),
        (RMax, {"m": 0}, "m must be >= 1"),
        (GPQMFRL, {"q_init": float("nan")}, "q_init must be a finite number"),
        (GPQMFRL, {"sigma_th": float("nan")}, "sigma_th must be a finite number"),
        (GPQMFRL, {"epsilon": 1.5}, "epsilon must be <= 1"),
        (GPQMFRL, {"action_scale": 0.0}, "action_scale must be > 0"),
        (GPQMFRL, {"inducing_fraction": float("nan")}, "inducing_fraction must be a finite"),
        (GPQMFRL, {"refresh_every": 0}, "refresh_every must be >= 1"),
        (GPQMFRL, {"hyperparameters": "batch", "fit_fidelity": 5}, "fit_fidelity must be"),
        (GPQMFRL, {"hyperparameters": "online", "fit_every": 2.5}, "fit_every must be a whole"),
    ],
)
def test_bad_constructor_values_name_the_argument(
    cls: type[Any], kwargs: dict[str, Any], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        cls(chain(), **kwargs)


def test_a_switching_rule_without_the_methods_is_refused() -> None:
    with pytest.raises(TypeError, match="switching_rule must have"):
        GPVIMFRL(chain(), switching_rule=object())  # type: ignore[arg-type]


# ---------------------------------------------------------------------- planning inputs
def test_a_reward_fn_returning_none_is_refused_at_construction() -> None:
    with pytest.raises(ValueError, match=r"reward_fn.*must return a number"):
        GPVIMFRL(chain(), reward_fn=lambda s, a, s2: None)


def test_a_reward_fn_returning_nan_is_refused() -> None:
    with pytest.raises(ValueError, match="rewards must be finite"):
        RMaxMFRL(chain(), reward_fn=lambda s, a, s2: float("nan"))


def test_grids_with_nan_bounds_or_fractional_counts_are_refused() -> None:
    with pytest.raises(ValueError, match="must be finite"):
        Grid([0.0, np.nan], [1.0, 1.0], (2, 2))
    with pytest.raises(ValueError, match="whole numbers"):
        Grid([0.0], [1.0], (2.5,))


def test_a_grid_covering_part_of_the_observation_space_is_refused() -> None:
    space = chain().observation_space
    low, high = float(space.low[0]), float(space.high[0])
    part = Grid([low - 0.5], [(low + high) / 2], (5,))
    with pytest.raises(ValueError, match="less than the observation space"):
        GPVIMFRL(chain(), grid=part)


# ---------------------------------------------------------------------- learn and predict
@pytest.mark.parametrize("steps", [-5, 2.5, "10"])
def test_learn_refuses_a_bad_budget(steps: Any) -> None:
    with pytest.raises(ValueError, match="total_timesteps"):
        GPQMFRL(chain(), seed=0).learn(steps)
    with pytest.raises(ValueError, match="total_timesteps"):
        Direct(GPQ, chain(), seed=0).learn(steps)


def test_learn_zero_takes_no_sample() -> None:
    model = GPVIMFRL(chain(), seed=0).learn(0)
    assert model.num_timesteps == 0 and model.samples_per_fidelity.tolist() == [0, 0]


@pytest.mark.parametrize("cls", [GPVIMFRL, RMaxMFRL, GPQMFRL])
def test_predict_refuses_nan_and_misshapen_observations(cls: type[Any]) -> None:
    model = cls(chain(), seed=0).learn(20)
    with pytest.raises(ValueError, match="NaN"):
        model.predict(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        model.predict(np.zeros((2, 3), dtype=np.float32))
    action, _ = model.predict(np.array([1.0], dtype=np.float32))
    assert int(action) in range(2), "the model is still usable after refusing bad input"


# ---------------------------------------------------------------------- save / load
def test_load_uses_the_archives_planning_inputs_when_the_chain_has_none(tmp_path: Path) -> None:
    full = chain().unwrapped
    bare = MultiFidelityEnv(full.envs, full.state_maps, full.costs.tolist())
    model = GPVIMFRL(
        bare, reward_fn=full.reward_fn, terminal_fn=full.terminal_fn, grid=full.grid, seed=0
    ).learn(40)
    model.save(tmp_path / "m.zip")
    bare2 = MultiFidelityEnv(chain().unwrapped.envs, full.state_maps, full.costs.tolist())
    loaded = GPVIMFRL.load(tmp_path / "m.zip", env=bare2)
    obs = np.array([[0.0], [3.0], [7.0]], dtype=np.float32)
    assert np.array_equal(loaded.predict(obs)[0], model.predict(obs)[0])
    assert loaded.samples_per_fidelity.tolist() == model.samples_per_fidelity.tolist()
    loaded.learn(10)  # and it can go on learning there
    assert loaded.num_timesteps == 50


@pytest.mark.parametrize(
    ("saver", "loader", "match"),
    [
        (GPVIMFRL, GPQMFRL, "saved by GPVIMFRL"),
        (GPQ, GPQMFRL, "saved by GPQ"),
        (RMaxMFRL, RMax, "saved by RMaxMFRL"),
    ],
)
def test_loading_another_learners_archive_names_the_saver(
    saver: type[Any], loader: type[Any], match: str, tmp_path: Path
) -> None:
    saver(chain(), seed=0).learn(10).save(tmp_path / "m.zip")
    with pytest.raises(TypeError, match=match):
        loader.load(tmp_path / "m.zip", env=chain())


def test_a_baseline_load_of_a_learner_archive_says_so(tmp_path: Path) -> None:
    GPQMFRL(chain(), seed=0).learn(10).save(tmp_path / "m.zip")
    with pytest.raises(TypeError, match="not a baseline's archive"):
        Direct.load(tmp_path / "m.zip")


def test_set_env_onto_a_chain_of_other_levels_keeps_the_model_usable() -> None:
    model = GPQMFRL(chain(), seed=0).learn(30)
    before = model.samples_per_fidelity.tolist()
    with pytest.raises(ValueError, match=r"2 levels.*has 3"):
        model.set_env(gym.make("mf_gym/ChainWalk3-v0"))
    assert model.samples_per_fidelity.tolist() == before
    model.learn(10)
    assert model.num_timesteps == 40


# ---------------------------------------------------------------------- archives (issue 30)
@pytest.fixture(scope="module")
def archives(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A learner's archive and files that are not one: a plain SB3 archive, a zip of something
    else, a truncated archive, a text file."""
    import zipfile

    from stable_baselines3 import DQN

    folder = tmp_path_factory.mktemp("archives")
    good = folder / "good.zip"
    GPQMFRL(chain(), seed=0).learn(10).save(good)
    DQN("MlpPolicy", "CartPole-v1", learning_starts=0).save(folder / "sb3.zip")
    with zipfile.ZipFile(folder / "other.zip", "w") as z:
        z.writestr("notes.txt", "not a model")
    (folder / "truncated.zip").write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    (folder / "text.zip").write_text("hello")
    return {p.stem: p for p in folder.iterdir()}


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("sb3", r"sb3.zip: an SB3 archive of DQN .* load it with stable_baselines3.DQN.load"),
        ("other", r"other.zip: a zip archive but not a saved model \(it holds notes.txt"),
        ("truncated", r"truncated.zip: not a zip archive \(truncated"),
        ("text", r"text.zip: not a zip archive"),
        ("missing", r"missing.zip: no such file"),
    ],
)
def test_loading_what_is_not_a_learners_archive_names_the_file(
    archives: dict[str, Path], name: str, match: str
) -> None:
    from mf_agents.common.base import ArchiveError

    path = archives.get(name, archives["good"].with_name(f"{name}.zip"))
    with pytest.raises(ArchiveError, match=match):
        GPQMFRL.load(path, env=chain())
    assert GPQMFRL.load(archives["good"], env=chain()).num_timesteps == 10


def test_a_path_without_suffix_loads_its_zip_or_names_both(archives: dict[str, Path]) -> None:
    from mf_agents.common.base import ArchiveError

    assert GPQMFRL.load(archives["good"].with_suffix("")).num_timesteps == 10
    with pytest.raises(ArchiveError, match=r"nothing \(nor .*nothing.zip\): no such file"):
        GPQMFRL.load(archives["good"].with_name("nothing"))


def test_a_vector_env_given_to_a_learner_gets_our_message() -> None:
    with pytest.raises(TypeError, match=r"vector env of 2 copies: .* exactly one chain"):
        GPQMFRL(gym.make_vec(CHAIN, num_envs=2))


def test_a_baseline_load_of_what_is_not_a_zip_names_the_file(archives: dict[str, Path]) -> None:
    from mf_agents.common.base import ArchiveError

    for name in ("truncated", "text"):
        with pytest.raises(ArchiveError, match=rf"{name}.zip: not a zip archive"):
            Direct.load(archives[name])
    with pytest.raises(ArchiveError, match=r"missing\.zip: no such file"):
        Direct.load(archives["good"].with_name("missing.zip"))
