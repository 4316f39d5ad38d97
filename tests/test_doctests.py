"""The worked examples in the docstrings run: every project module whose source holds `>>>`
is imported and its doctests are run (one case per module, the option flags of
`python -m doctest`). A module with `>>>` but no example doctest collects (a prompt in a
comment, in a string, or in a docstring doctest cannot see) fails as well: the example
would otherwise never run."""

from __future__ import annotations

import doctest
import importlib

import pytest

from tests.test_layers import all_modules

DOCTEST_MODULES = sorted(name for name, f in all_modules().items()
                         if ">>>" in f.read_text(encoding="utf-8"))
"""Project modules whose source holds a `>>>` prompt."""


def run_doctests(module) -> tuple[int, int, str]:
    """(examples tried, examples failed, the failure report) of a module's doctests."""
    report: list[str] = []
    runner = doctest.DocTestRunner(optionflags=0)
    for test in doctest.DocTestFinder(exclude_empty=True).find(module):
        runner.run(test, out=report.append)
    result = runner.summarize(verbose=False)
    return result.attempted, result.failed, "".join(report)


def test_some_module_has_worked_examples():
    assert DOCTEST_MODULES, "no project module holds a >>> example"


@pytest.mark.parametrize("name", DOCTEST_MODULES)
def test_doctests_pass(name):
    tried, failed, report = run_doctests(importlib.import_module(name))
    assert tried > 0, f"{name}: the source holds '>>>' but doctest collects no example"
    assert failed == 0, f"{name}: {failed} of {tried} examples failed\n{report}"


def test_a_failing_or_hidden_example_is_caught(tmp_path, monkeypatch):
    (tmp_path / "doctest_probe_worked.py").write_text('"""\n>>> 1 + 1\n3\n"""\n')
    (tmp_path / "doctest_probe_hidden.py").write_text('PROMPT = ">>> "  # not a docstring\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    tried, failed, report = run_doctests(importlib.import_module("doctest_probe_worked"))
    assert (tried, failed) == (1, 1) and "Expected:\n    3\nGot:\n    2" in report
    assert run_doctests(importlib.import_module("doctest_probe_hidden"))[:2] == (0, 0)
