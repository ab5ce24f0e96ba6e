"""``docs/architecture.md`` stays true to the code.

* The class trees on the page are those of the public learners: every class that a family
  package exports (``__all__``) and that is an SB3 ``BaseAlgorithm`` or a ``WrappedLearner``,
  with its bases up to those roots.
* Every file or folder the page names exists.
* Every ``Class.attribute`` and every class name the page puts in backticks resolves.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

from stable_baselines3.common.base_class import BaseAlgorithm

from mf_agents.baselines.wrapped import WrappedLearner

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "architecture.md"

#: The packages whose ``__all__`` holds the public learners.
PUBLIC = (
    "mf_agents",
    "mf_agents.common",
    "mf_agents.model_based",
    "mf_agents.model_free",
    "mf_agents.deep",
    "mf_agents.baselines",
)
ROOTS: tuple[type, ...] = (BaseAlgorithm, WrappedLearner)

#: Where a class name on the page may live.
NAMESPACES = (
    *PUBLIC,
    "mf_agents.common.base",
    "mf_agents.common.protocols",
    "mf_agents.baselines.wrapped",
    "mf_agents.model_based.planner",
    "mf_agents.model_based.models",
    "mf_agents.model_free.qmodel",
    "mf_gym",
    "mf_gym.wrappers",
    "stable_baselines3.common.base_class",
)
#: Names the page uses for an instance of a class.
INSTANCES = {"chain": "MultiFidelityEnv", "switching_rule": "SwitchingRule", "model": None}


def _text() -> str:
    return PAGE.read_text(encoding="utf-8")


def code_edges() -> set[tuple[str, str]]:
    """``(parent, child)`` for every public learner and its bases up to a root."""
    edges: set[tuple[str, str]] = set()
    todo: list[type] = []
    for name in PUBLIC:
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            obj = getattr(module, attr)
            if isinstance(obj, type) and issubclass(obj, ROOTS) and obj not in ROOTS:
                todo.append(obj)
    seen: set[type] = set()
    while todo:
        cls = todo.pop()
        if cls in seen or cls in ROOTS:
            continue
        seen.add(cls)
        for base in cls.__bases__:
            if isinstance(base, type) and issubclass(base, ROOTS):
                edges.add((base.__name__, cls.__name__))
                todo.append(base)
    return edges


def page_edges(text: str) -> set[tuple[str, str]]:
    """``(parent, child)`` of every tree drawn in a ``text`` block of the page."""
    edges: set[tuple[str, str]] = set()
    for block in re.findall(r"^```text\n(.*?)^```", text, flags=re.S | re.M):
        if "──" not in block:
            continue
        stack: list[tuple[int, str]] = []
        for line in block.splitlines():
            m = re.match(r"^([│ ├└─]*)(\w+)\s*$", line)
            if not m:
                continue
            depth, name = len(m.group(1)) // 4, m.group(2)
            stack = stack[:depth]
            if stack:
                edges.add((stack[-1][1], name))
            stack.append((depth, name))
    return edges


def test_class_trees_match_the_code() -> None:
    page, code = page_edges(_text()), code_edges()
    assert page, "no class tree found on docs/architecture.md"
    missing = sorted(code - page)
    extra = sorted(page - code)
    assert not missing and not extra, (
        f"docs/architecture.md's class trees differ from the code: missing (parent, child) "
        f"{missing}; on the page but not in the code {extra}"
    )


def test_page_edges_parse_a_tree() -> None:
    tree = "```text\nA\n├── B\n│   └── C\n└── D\n```\n"
    assert page_edges(tree) == {("A", "B"), ("B", "C"), ("A", "D")}


def _spans(text: str) -> list[str]:
    prose = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    return re.findall(r"`([^`\n]+)`", prose)


def test_named_files_exist() -> None:
    missing = []
    for row in _text().splitlines():
        last_dir: Path | None = None
        for span in re.findall(r"`([^`\s]+)`", row):
            if not re.fullmatch(r"[\w./]+(\.py|/)", span):
                continue
            if "/" not in span.rstrip("/") and last_dir is not None:
                candidates = [last_dir / span]
            else:
                candidates = [ROOT / span, ROOT / "mf_agents" / span, ROOT / "mf_gym" / span]
            found = next((c for c in candidates if c.exists()), None)
            if found is None:
                missing.append(span)
            else:
                last_dir = found if found.is_dir() else found.parent
    assert not missing, f"docs/architecture.md names files that do not exist: {missing}"


def _resolve(name: str) -> object | None:
    for ns in NAMESPACES:
        module = importlib.import_module(ns)
        if hasattr(module, name):
            return getattr(module, name)
    return None


def test_named_classes_and_members_exist() -> None:
    from mf_agents.common.base import MultiFidelityAlgorithm

    unknown = []
    for span in _spans(_text()):
        if span.endswith((".py", "/")):
            continue  # a file: test_named_files_exist
        m = re.fullmatch(r"(\w+)\.(\w+)(\(.*\))?", span)
        if m:
            owner_name = INSTANCES.get(m.group(1), m.group(1))
            if owner_name is None:
                continue
            owner = _resolve(owner_name)
            if owner is None and m.group(1)[0].isupper():
                unknown.append(span)
            elif owner is not None and not hasattr(owner, m.group(2)):
                unknown.append(span)
            continue
        m = re.fullmatch(r"(_\w+)\(.*\)", span)
        if m:
            if not hasattr(MultiFidelityAlgorithm, m.group(1)):
                unknown.append(span)
            continue
        is_name = re.fullmatch(r"[A-Z]\w+", span) and span not in ("True", "False", "None")
        if is_name and _resolve(span) is None:
            unknown.append(span)
    assert not unknown, f"docs/architecture.md names what the code does not have: {unknown}"
