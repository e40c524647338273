"""Packaging: what `pip install` puts into site-packages.

The library installs as ``juggle_analysis``; the application folders
(pipelines/, reports/, synthetic/) install under the ``juggle`` namespace, so
no generic top-level module (``pipelines``, ``reports``, ``synthetic``) is
importable after an install.
"""

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FOLDERS = {"juggle_analysis": "juggle_analysis", "pipelines": "juggle.pipelines", "reports": "juggle.reports",
           "synthetic": "juggle.synthetic"}  # fmt: skip


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def test_every_package_folder_is_installed_under_its_namespaced_name():
    st = _pyproject()["tool"]["setuptools"]
    listed = set(st["packages"])
    want = set()
    for folder, name in FOLDERS.items():
        for init in (REPO / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(REPO / folder).parts
            want.add(".".join((name, *rel)))
    assert want == listed, f"packages missing from pyproject: {want - listed}; listed but absent: {listed - want}"
    assert st["package-dir"] == {v: k for k, v in FOLDERS.items() if k != "juggle_analysis"}


def test_license_file_matches_pyproject():
    lic = _pyproject()["project"]["license"]["text"]
    assert lic == "MIT"
    assert (REPO / "LICENSE").read_text().startswith("MIT License")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel built from a copy of the sources (no stale build/ folder of the checkout)."""
    src = tmp_path_factory.mktemp("src")
    for f in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(REPO / f, src / f)
    for folder in FOLDERS:
        shutil.copytree(REPO / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", str(src), "-w", str(out)],
                       capture_output=True, text=True)  # fmt: skip
    if r.returncode:
        pytest.fail(f"building the wheel failed:\n{r.stdout}\n{r.stderr}")
    (whl,) = out.glob("*.whl")
    return whl


def test_wheel_exposes_no_generic_top_level_modules(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert top == {"juggle", "juggle_analysis", next(t for t in top if t.endswith(".dist-info"))}
    # the namespace holds exactly the application packages, with their TOML defaults
    assert "juggle/__init__.py" not in names
    assert {n.split("/")[1] for n in names if n.startswith("juggle/")} == {"pipelines", "reports", "synthetic"}
    assert "juggle/pipelines/chapter8.toml" in names and "juggle/synthetic/defaults.toml" in names
    ep = next(n for n in names if n.endswith("entry_points.txt"))
    assert "juggle = juggle.pipelines.cli:main" in zipfile.ZipFile(wheel).read(ep).decode()


def test_installed_wheel_imports_and_runs_without_the_checkout(wheel, tmp_path):
    """Unpacked into a target folder: `juggle --version` works from a folder with no sources in it."""
    target = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(target)
    code = (
        "import sys, importlib.util as u\n"
        "sys.path[:0] = [sys.argv[1]]\n"
        "for m in ('pipelines', 'reports', 'synthetic'):\n"
        "    assert u.find_spec(m) is None, m\n"
        "import juggle.pipelines.cli as c\n"
        "assert c.__file__.startswith(sys.argv[1]), c.__file__\n"
        "sys.argv = ['juggle', '--version']\n"
        "c.main()\n"
    )
    r = subprocess.run([sys.executable, "-c", code, str(target)], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "juggle" in r.stdout.lower()
