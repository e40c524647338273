"""docs/model.md, the model description a reviewer checks, against the one place the defaults
live (synthetic/defaults.toml): every parameter of the subject's planner ([controller]) has a row
with its default, and every population, physics and recording parameter is named."""

import re
import tomllib
from pathlib import Path

from juggle.synthetic.config import load_defaults

DOC = (Path(__file__).resolve().parents[1] / "docs" / "model.md").read_text(encoding="utf-8")


def _rows():
    """{key: default cell} of the table rows whose first cell is one backticked name."""
    out = {}
    cell = r"((?:[^|\\]|\\.)*)"  # a table cell; "\|" inside it is an escaped bar
    for m in re.finditer(rf"^\| `([a-z_0-9]+)` \|{cell}\|{cell}\|", DOC, flags=re.M):
        out.setdefault(m.group(1), m.group(3).strip())
    return out


def test_every_controller_parameter_has_a_row_with_its_default():
    rows = _rows()
    defaults = load_defaults()["controller"]
    missing = sorted(set(defaults) - set(rows))
    assert not missing, f"[controller] keys without a row in docs/model.md: {missing}"
    for key, value in defaults.items():
        cell = tomllib.loads(f"x = {rows[key]}")["x"]
        assert cell == value, f"docs/model.md gives {key} = {rows[key]}, defaults.toml {value!r}"


def test_every_population_physics_and_recording_parameter_is_named():
    cfg = load_defaults()
    for table in ("population", "physics", "recording"):
        missing = [k for k in cfg[table] if not re.search(rf"`(\[{table}\] |{table}\.)?{k}`", DOC)]
        assert not missing, f"[{table}] keys not named in docs/model.md: {missing}"
