"""The layers: the library (``mf_agents``, ``mf_gym``) never imports the benchmark
(``mfrl_bench``), at the top of a module or inside a function."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ("mf_agents", "mf_gym")
BENCH = "mfrl_bench"


def imported_modules(path: Path, package: str) -> set[str]:
    """Every module ``path`` imports anywhere in its body (relative imports resolved against
    ``package``, the dotted name of the package holding ``path``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = parts[: len(parts) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            names.add(module)
            names.update(f"{module}.{alias.name}" for alias in node.names)
    return names


def package_of(path: Path) -> str:
    """The dotted package holding the module at ``path`` (a path under :data:`ROOT`)."""
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts if rel.name == "__init__" else rel.parts[:-1]
    return ".".join(p for p in parts if p != "__init__")


def _is_bench(name: str) -> bool:
    return name == BENCH or name.startswith(f"{BENCH}.")


def test_imported_modules_sees_function_level_and_relative_imports(tmp_path: Path) -> None:
    source = tmp_path / "m.py"
    source.write_text("def f():\n    import mfrl_bench.cli\n    from ..x import y\n")
    names = imported_modules(source, "mf_agents.common")
    assert "mfrl_bench.cli" in names
    assert "mf_agents.x.y" in names


@pytest.mark.parametrize("package", LIBRARY)
def test_library_does_not_import_the_benchmark(package: str) -> None:
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, f"no modules under {package}"
    offenders = {
        str(f.relative_to(ROOT)): sorted(
            n for n in imported_modules(f, package_of(f)) if _is_bench(n)
        )
        for f in files
    }
    assert {f: n for f, n in offenders.items() if n} == {}


def bench_import_graph() -> dict[str, set[str]]:
    """Module → the benchmark's modules it imports (anywhere in its body, ``TYPE_CHECKING``
    blocks and function-level imports included), over every module of ``mfrl_bench``."""
    files = {
        ".".join(f.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__"): f
        for f in sorted((ROOT / BENCH).rglob("*.py"))
    }
    graph: dict[str, set[str]] = {}
    for module, path in files.items():
        names = imported_modules(path, package_of(path))
        # ``from mfrl_bench import plotting`` names the module ``mfrl_bench.plotting``
        graph[module] = {n for n in names if n in files and n != module and n != BENCH}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str]:
    """One cycle of ``graph`` as ``[a, b, ..., a]``; ``[]`` when it has none.

    Example:
        >>> find_cycle({"a": {"b"}, "b": {"a"}})
        ['a', 'b', 'a']
        >>> find_cycle({"a": {"b"}, "b": set()})
        []
    """
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> list[str]:
        if node in path:
            return [*path[path.index(node) :], node]
        if node in done:
            return []
        for child in sorted(graph.get(node, ())):
            cycle = visit(child, [*path, node])
            if cycle:
                return cycle
        done.add(node)
        return []

    for start in sorted(graph):
        cycle = visit(start, [])
        if cycle:
            return cycle
    return []


def test_find_cycle_finds_a_three_module_circle() -> None:
    graph = {"callbacks": {"trials"}, "trials": {"registry"}, "registry": {"callbacks"}}
    assert find_cycle(graph) == ["callbacks", "trials", "registry", "callbacks"]
    assert find_cycle({**graph, "registry": set()}) == []


def test_benchmark_has_no_import_cycle() -> None:
    graph = bench_import_graph()
    assert {"mfrl_bench.trials", "mfrl_bench.registry", "mfrl_bench.spec"} <= set(graph)
    assert "mfrl_bench.spec" in graph["mfrl_bench.trials"]
    assert find_cycle(graph) == []


def test_spec_is_the_benchmarks_leaf() -> None:
    """The trial and experiment types import nothing of the benchmark or the library."""
    path = ROOT / BENCH / "spec.py"
    names = imported_modules(path, BENCH)
    assert not {n for n in names if n.split(".")[0] in (BENCH, *LIBRARY)}


def test_settings_files_are_package_data_and_read_back() -> None:
    import tomllib

    from mfrl_bench.settings import available, hyperparams

    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    globs = config["tool"]["setuptools"]["package-data"][BENCH]
    files = sorted((ROOT / BENCH / "hyperparams").glob("*.yml"))
    assert files and all(any(f.match(f"{BENCH}/{g}") for g in globs) for f in files)
    assert available() == [f.stem for f in files]
    settings = hyperparams("deep")
    settings["dqn"]["policy_kwargs"]["net_arch"].append(1)  # a copy: the next read is intact
    assert hyperparams("deep")["dqn"]["policy_kwargs"]["net_arch"] == [64, 64]


def test_an_unknown_settings_file_lists_the_files() -> None:
    from mfrl_bench.settings import hyperparams

    with pytest.raises(KeyError, match="no settings file 'dqn'; choose from: cross_fidelity, deep"):
        hyperparams("dqn")


def test_budgets_build_the_dataclass_and_name_a_missing_section() -> None:
    from mfrl_bench.deep import BUDGETS, DeepBudget
    from mfrl_bench.settings import budgets

    assert budgets("deep_budgets", "dqn", DeepBudget) == BUDGETS
    assert all(isinstance(b, DeepBudget) for b in BUDGETS.values())
    with pytest.raises(KeyError, match=r"deep_budgets\.yml has no section 'ppo'; choose from: dqn"):
        budgets("deep_budgets", "ppo", DeepBudget)
