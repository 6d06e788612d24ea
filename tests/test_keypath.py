"""One key-path grammar for --set overrides and Monte Carlo files (cellshape.scenario.keypath)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from cellshape.scenario import keypath, schema as scenario
from cellshape.studies import montecarlo as mcmod
from cellshape.support.errors import ScenarioError

sys.path.insert(0, str(Path(__file__).parent))
from test_montecarlo import MC, write_mc  # noqa: E402


@pytest.mark.parametrize("text, parts", [
    ("cells[1].shape.a", ("cells", 1, "shape", "a")),
    ("cells.1.shape.a", ("cells", 1, "shape", "a")),
    ("a[0][2].b", ("a", 0, 2, "b")),
    ("motility.V", ("motility", "V")),
])
def test_parse_and_format_round_trip(text, parts):
    assert keypath.parse(text, "<src>") == parts
    assert keypath.parse(keypath.format(parts), "<src>") == parts
    assert keypath.format(parts) == text.replace(".1.", "[1].")


@pytest.mark.parametrize("bad", ["cells[x].E_c", "cells[1.E_c", "cells[].E_c", "cells[-1].E_c",
                                 "a..b", ""])
def test_a_malformed_path_is_the_same_error_in_both_files(tmp_path, bad):
    with pytest.raises(ScenarioError, match="expected a key path like cells\\[1\\].shape.a"):
        scenario.load("two_cell_contact", [f"{bad}=1"])
    path = write_mc(tmp_path, {**MC, "parameters": {bad: {"uniform": [1, 2]}}})
    with pytest.raises(ScenarioError) as info:
        mcmod.load(path)
    assert f": parameters.{bad}: expected a key path like cells[1].shape.a" in str(info.value)


def test_dotted_indices_mean_the_same_in_overrides_and_monte_carlo_files(tmp_path):
    s = scenario.load("two_cell_contact", ["cells.1.E_c=3"])
    assert s.cells[1].E_c == 3.0
    path = write_mc(tmp_path, {**MC, "parameters": {"cells.0.E_c": {"fixed": [2, 3]}},
                               "variants": {"one": {}}})
    mc = mcmod.load(path)
    assert list(mc.variants["one"].distributions) == ["cells[0].E_c"]     # canonical form
    sample = mc.sample("one", 1)
    assert sample.parameters == {"cells[0].E_c": 3} and sample.data["cells"][0]["E_c"] == 3


def test_assign_copies_on_write_and_merges_mappings_on_request():
    inner = {"R": 5, "kind": "circle"}
    data = {"cells": [{"shape": inner}]}
    out = keypath.assign(dict(data), ("cells", 0, "shape", "R"), 7, "<src>")
    assert out["cells"][0]["shape"]["R"] == 7 and inner["R"] == 5      # the input is untouched
    merged = keypath.assign({"s": dict(inner)}, ("s",), {"R": 9}, "<src>", merge=True)
    assert merged["s"] == {"R": 9, "kind": "circle"}
    other = keypath.assign({"s": dict(inner)}, ("s",), {"kind": "ellipse", "a": 2}, "<src>",
                           merge=True)
    assert other["s"] == {"kind": "ellipse", "a": 2}                    # another kind replaces
    with pytest.raises(ScenarioError, match="cells\\[3\\]: expected an index below 1"):
        keypath.assign(data, ("cells", 3, "E_c"), 1, "<src>")
