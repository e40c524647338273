"""The head-eye models' parameters live in synthetic/defaults.toml: every parameter the models read
is in the [headeye] / [headeye_simple] tables and every key of those tables is read."""

import numpy as np
import pytest
from juggle.synthetic import config as cfgmod
from juggle.synthetic import headeye as he
from juggle.synthetic import headeye_simple as hs
from juggle.synthetic.physics import Apparatus


class Reads(dict):
    """A nested mapping that records the dotted paths of the keys read from it."""

    def __init__(self, d, log, path=""):
        super().__init__({k: Reads(v, log, f"{path}{k}.") if isinstance(v, dict) else v for k, v in d.items()})
        self.log, self.path = log, path

    def __getitem__(self, k):
        v = super().__getitem__(k)
        if not isinstance(v, Reads):
            self.log.add(self.path + k)
        return v

    def items(self):
        return [(k, self[k]) for k in self.keys()]


def leaves(d, path=""):
    out = set()
    for k, v in d.items():
        out |= leaves(v, f"{path}{k}.") if isinstance(v, dict) else {path + k}
    return out


def test_full_model_reads_exactly_the_headeye_table():
    table = cfgmod.load_defaults()["headeye"]
    log = set()
    he._draw_subject(np.random.default_rng(1), Reads(table, log))
    assert log == leaves(table)


def test_simple_model_reads_exactly_the_headeye_simple_table():
    table = cfgmod.load_defaults()["headeye_simple"]
    log = set()
    par = hs.draw_eye_params(np.random.default_rng(2), Reads(table, log))
    t = np.arange(0, 1, 0.005)
    anth = cfgmod.load_defaults()["headeye"]["anthropometry"]
    hs.simulate_headeye_simple(
        t, np.ones(t.size, bool), par, Apparatus(), np.random.default_rng(3), 4.0, anth, Reads(table, log)
    )
    assert log == leaves(table)


def test_unknown_headeye_keys_are_rejected():
    with pytest.raises(ValueError, match="unknown key headeye.helmet.bogus"):
        he.draw_headeye_subject(np.random.default_rng(0), {"helmet": {"bogus": 1.0}})
    with pytest.raises(ValueError, match="unknown key headeye.pursuit.gainz"):
        cfgmod.merge(cfgmod.load_defaults(), {"headeye": {"pursuit": {"gainz": [0.8, 0.9]}}})
    with pytest.raises(ValueError, match="unknown key headeye_simple.drift"):
        cfgmod.merge(cfgmod.load_defaults(), {"headeye_simple": {"drift": 1.0}})


def test_a_headeye_override_reaches_the_drawn_subject():
    cfg = cfgmod.merge(cfgmod.load_defaults(), {"headeye": {"helmet": {"half_width_m": 0.08}}})
    p = he.draw_headeye_subject(np.random.default_rng(0), cfg["headeye"])
    assert p["helmet"]["half_width_m"] == 0.08
