"""The import graph (grimp, every import statement, inside functions too): workers/ has no cycle and
imports nothing from api/; tests/ and bench/ share what they both need through the product (devkit/),
never through each other."""

from __future__ import annotations

import graphlib
import textwrap

import grimp
import pytest

from tests.stack import ROOT

@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    return grimp.build_graph("workers", "tests", "bench", "devkit", "core", include_external_packages=True,
                             cache_dir=None)


def import_cycle(graph: grimp.ImportGraph, package: str) -> list[str] | None:
    """One cycle among the modules of ``package`` (as [a, b, ..., a]), or None when there is none."""
    modules = {m for m in graph.modules if m == package or m.startswith(package + ".")}
    sorter = graphlib.TopologicalSorter({m: graph.find_modules_directly_imported_by(m) & modules
                                         for m in modules})
    try:
        sorter.prepare()
    except graphlib.CycleError as exc:
        return list(exc.args[1])
    return None


def imports_between(graph: grimp.ImportGraph, importers: str, imported: str) -> list[str]:
    """Each import of a module of ``imported`` by a module of ``importers``, as 'importer:line -> imported'."""
    found = graph.find_matching_direct_imports(import_expression=f"{importers} -> {imported}")
    return sorted(f"{i['importer']}:{d['line_number']} -> {i['imported']}" for i in found
                  for d in graph.get_import_details(importer=i["importer"], imported=i["imported"]))


def test_the_graph_is_this_checkout():
    import workers

    assert list(workers.__path__) == [str(ROOT / "workers")]  # a regular package: no other checkout's portion


def test_workers_modules_import_one_another_without_a_cycle(graph):
    assert import_cycle(graph, "workers") is None, import_cycle(graph, "workers")
    # the app module is configuration: it imports no task, no sweeper, nothing of workers/
    assert not imports_between(graph, "workers.app", "workers.**")
    # producers enqueue by task name (workers/dispatch.py): only the worker loads the tasks, by name
    assert not imports_between(graph, "**", "workers.tasks")


def test_workers_import_nothing_from_the_api(graph):
    assert "api" in graph.modules  # the API, as an outside package: an import of it would show
    assert not imports_between(graph, "workers.**", "api")
    assert not imports_between(graph, "core.**", "api")  # what workers import from core (the beacon's key)


def test_tests_import_no_benchmark_code_and_benchmarks_no_test_helpers(graph):
    from_tests = imports_between(graph, "tests.**", "bench.**")
    assert not from_tests, from_tests
    assert not imports_between(graph, "bench.**", "tests.**")
    assert not imports_between(graph, "devkit.**", "tests.**") and not imports_between(graph, "devkit.**", "bench.**")


def test_a_cycle_held_together_by_an_import_inside_a_function_is_found(tmp_path, monkeypatch):
    package = tmp_path / "cyclic"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from . import b\n")
    (package / "b.py").write_text(textwrap.dedent("""\
        def later():
            from .a import something
            return something
        """))
    (package / "c.py").write_text("from . import a\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    cyclic = grimp.build_graph("cyclic", cache_dir=None)
    cycle = import_cycle(cyclic, "cyclic")
    assert cycle is not None and set(cycle) == {"cyclic.a", "cyclic.b"} and cycle[0] == cycle[-1]
    (package / "b.py").write_text("def later():\n    return 1\n")
    assert import_cycle(grimp.build_graph("cyclic", cache_dir=None), "cyclic") is None
