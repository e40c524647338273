"""The examples in the docstrings run and give what they show (numpydoc "Examples" sections of the
library, the pipelines, the reports and the generator)."""

import doctest
import importlib
import pkgutil

import pytest

PACKAGES = ["juggle_analysis", "juggle.pipelines", "juggle.reports", "juggle.synthetic"]


def _modules():
    out = []
    for name in PACKAGES:
        pkg = importlib.import_module(name)
        out.append(name)
        out += [m.name for m in pkgutil.walk_packages(pkg.__path__, prefix=name + ".")]
    return sorted(set(out))


MODULES = _modules()


def test_the_packages_have_examples():
    finder = doctest.DocTestFinder()
    n = sum(len([t for t in finder.find(importlib.import_module(m)) if t.examples]) for m in MODULES)
    assert n >= 15  # docstrings with an example, the generator's and the library's together


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    mod = importlib.import_module(name)
    res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, report=False)
    assert res.failed == 0, f"{name}: {res.failed} of {res.attempted} docstring examples fail"
