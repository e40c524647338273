"""The generator candidates under ``benchmarks/candidates`` stay valid configurations: each merges
over the defaults, validates, builds the controller's and the recording's parameters, and draws a
population -- so a renamed key of the generator fails here rather than in a long benchmark run."""

import tomllib
from pathlib import Path

import pytest
from juggle.synthetic.config import load_defaults, merge, validate
from juggle.synthetic.controller import ControllerParams, RecordingParams
from juggle.synthetic.study import _rng
from juggle.synthetic.subject import draw_population

CANDIDATES = sorted((Path(__file__).resolve().parents[1] / "benchmarks" / "candidates").glob("*.toml"))


def test_there_are_candidates():
    assert len(CANDIDATES) >= 4


@pytest.mark.parametrize("path", CANDIDATES, ids=[p.stem for p in CANDIDATES])
def test_candidate_is_a_valid_generator_configuration(path):
    with open(path, "rb") as fh:
        over = tomllib.load(fh)
    cfg = merge(load_defaults(), over)
    validate(cfg)
    ControllerParams.from_dict(cfg["controller"])
    RecordingParams.from_dict(cfg["recording"])
    subjects = draw_population(cfg["population"], 3, _rng(1, 0))
    # every population value the candidate sets is what the drawn subjects carry
    for key, dist in over.get("population", {}).items():
        if dist.get("dist") == "const":
            assert all(getattr(s, key) == pytest.approx(dist["value"]) for s in subjects), key


def test_a_misspelt_candidate_key_is_refused():
    cfg = merge(load_defaults(), {"population": {"motor_nosie": {"dist": "const", "value": 0.1}}})
    with pytest.raises(ValueError, match="motor_nosie"):
        draw_population(cfg["population"], 3, _rng(1, 0))
