"""mkdocs hook: the parts of the docs made from the registry of learners (`mf_agents/registry.py`).

On a page, the line ``<!-- registry: learners -->`` becomes the table of every registered
learner (name, command-line name, class, family, levels, observations, actions), and
``<!-- registry: api -->`` the API reference of each learner's class. A learner registered
there is in the docs without a line here. ``mkdocs.yml`` names this file under ``hooks``;
``tests/test_registry.py`` renders the pages with it.
"""

from __future__ import annotations

import posixpath
from typing import Any

from mf_agents.registry import LEARNERS, Learner

TABLE = "<!-- registry: learners -->"
API = "<!-- registry: api -->"
#: The page that the API marker is on, relative to ``docs/``.
API_PAGE = "api/learners.md"


def _title(entry: Learner) -> str:
    """The learner's name as its summary starts (``"GP-VI-MFRL"``)."""
    return entry.summary.partition(":")[0]


def _link(target: str, page: str) -> str:
    """``target`` (relative to ``docs/``, maybe with an anchor) as seen from ``page``."""
    path, _, anchor = target.partition("#")
    rel = posixpath.relpath(path, posixpath.dirname(page) or ".")
    return rel + (f"#{anchor}" if anchor else "")


def learners_table(page: str) -> str:
    """The table of every registered learner, its links relative to ``page`` (under docs/)."""
    rows = [
        "| learner | `mfrl run` | class | family | levels | observations | actions |",
        "|---|---|---|---|---|---|---|",
    ]
    for e in LEARNERS.values():
        docs = _link(e.docs or f"{API_PAGE}#{e.module}.{e.class_name}", page)
        cls = f"[`{e.class_name}`][{e.module}.{e.class_name}]"
        obs = {"grid": "1-D `Box` on a grid", "Box": "flat `Box`", "any": "the inner learner's"}
        actions = " / ".join(f"`{a}`" for a in e.actions)
        rows.append(
            f"| [{_title(e)}]({docs}) | `{e.name}` | {cls} | {e.family} | {e.levels} "
            f"| {obs[e.observations]} | {actions} |"
        )
    return "\n".join(rows)


def api_reference() -> str:
    """A ``:::`` block of mkdocstrings for each registered learner's class."""
    return "\n\n".join(f"::: {e.module}.{e.class_name}" for e in LEARNERS.values())


def render(markdown: str, page: str) -> str:
    """``markdown`` of ``page`` (relative to ``docs/``) with its registry markers filled in."""
    return markdown.replace(TABLE, learners_table(page)).replace(API, api_reference())


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    """mkdocs' hook: fill in the markers of every page."""
    return render(markdown, page.file.src_uri)
