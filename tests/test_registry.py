"""The registry of learners (`mf_agents/registry.py`) is the one list: ``mf_agents``' exports,
the ``mfrl`` command, the contract suite and the docs read it, so that a new learner is its own
file plus one entry (shown with the reference learner, Tabular Q-MFRL)."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from test_docs import _project_files

import mf_agents
from mf_agents.baselines.wrapped import WrappedLearner
from mf_agents.common import MultiFidelityAlgorithm
from mf_agents.registry import LEARNERS, learner

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _module(path: Path) -> Any:
    spec = importlib.util.spec_from_file_location(f"_registry_test_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_reading_the_registry_imports_no_learner() -> None:
    code = (
        "import sys, mf_agents, mfrl_bench.registry as cli\n"
        "assert mf_agents.__all__ and list(cli.LEARNERS)\n"
        "heavy = ('torch', 'stable_baselines3', 'mf_agents.model_based', 'mf_agents.deep')\n"
        "print([m for m in heavy if m in sys.modules])"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_every_entry_is_a_learner_that_mf_agents_exports() -> None:
    for entry in LEARNERS.values():
        assert re.fullmatch(r"[a-z0-9]+(-[a-z0-9]+)*", entry.name), entry.name
        cls = entry.load()
        assert getattr(mf_agents, entry.class_name) is cls and entry.class_name in mf_agents.__all__
        assert issubclass(cls, BaseAlgorithm | WrappedLearner), entry.name
        assert entry.wraps == issubclass(cls, WrappedLearner), entry.name
        if issubclass(cls, MultiFidelityAlgorithm):
            # the base's check (MF-DQN's narrows it to Discrete on its own)
            assert set(entry.actions) <= {s.__name__ for s in cls.action_spaces}, entry.name
            assert entry.multi_fidelity != (entry.levels == "top only")
        assert entry.docs is None or (DOCS / entry.docs).is_file(), entry.docs
    assert learner("mf-dqn").class_name in mf_agents.__all__  # once not exported at all


def test_the_command_knows_every_learner_by_its_registered_name() -> None:
    from mfrl_bench.registry import LEARNERS as COMMAND

    assert list(COMMAND) == list(LEARNERS)
    for name, spec in COMMAND.items():
        entry = LEARNERS[name]
        assert (spec.target, spec.baseline, spec.description) == (
            entry.target,
            entry.wraps,
            entry.summary,
        )


def test_the_contract_suite_covers_every_learner() -> None:
    cl = _module(ROOT / "tests" / "agents" / "contract_learners.py")
    tested = {cl.split(case)[0] for case in cl.CASES}
    for entry in LEARNERS.values():
        assert cl.cases_of(entry), f"{entry.name} wraps a learner: give it a case in WRAPPED"
        assert set(cl.cases_of(entry)) <= tested
    assert set(cl.SMALL) <= set(LEARNERS)
    assert {name for name, _, _ in cl.WRAPPED.values()} <= set(LEARNERS)


def test_the_docs_list_every_learner() -> None:
    hook = _module(DOCS / "scripts" / "registry_pages.py")
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text().replace("!!python/name:", ""))
    assert "docs/scripts/registry_pages.py" in config["hooks"]
    nav = yaml.safe_dump(config["nav"])
    index = (DOCS / "learners" / "index.md").read_text()
    api = (DOCS / hook.API_PAGE).read_text()
    assert hook.TABLE in index and hook.API in api and hook.API_PAGE in nav
    table = hook.render(index, "learners/index.md")
    for entry in LEARNERS.values():
        (row,) = [r for r in table.splitlines() if f"| `{entry.name}` |" in r]
        link = re.match(r"\| \[[^]]+\]\(([^)#]+)", row)
        assert link and (DOCS / "learners" / link.group(1)).resolve().is_file(), row
        assert entry.docs is None or entry.docs in nav, f"{entry.docs} is not in mkdocs.yml's nav"
        assert f"::: {entry.module}.{entry.class_name}" in hook.render(api, hook.API_PAGE)


#: The reference learner's names, and the only places they may appear.
REFERENCE = ("TabularQMFRL", "tabular_q", "tabular-q-mfrl", "Tabular Q-MFRL")
ITS_FILES = {
    "mf_agents/model_free/tabular_q.py",  # the learner
    "mf_agents/registry.py",  # its one entry
    "tests/agents/test_tabular_q.py",  # its tests
    "tests/test_registry.py",  # this test
    "CHANGELOG.md",
}


def test_the_reference_learner_needs_its_file_and_one_registry_entry() -> None:
    pattern = re.compile("|".join(map(re.escape, REFERENCE)))
    elsewhere = []
    for path in _project_files():
        rel = path.relative_to(ROOT).as_posix()
        if rel in ITS_FILES or (rel.startswith("docs/") and rel.endswith(".md")):
            continue
        if pattern.search(path.read_text(encoding="utf-8", errors="replace")):
            elsewhere.append(rel)
    assert not elsewhere, f"the reference learner is named outside its file and entry: {elsewhere}"
    registry = (ROOT / "mf_agents" / "registry.py").read_text()
    assert [registry.count(name) for name in REFERENCE] == [1, 1, 1, 1], "one entry"
    assert [e.name for e in LEARNERS.values() if "tabular_q" in e.target] == ["tabular-q-mfrl"]
