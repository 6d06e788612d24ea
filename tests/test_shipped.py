"""The shipped scenarios are package data: found by name, inside the installed package."""
from __future__ import annotations

from pathlib import Path

import cellshape
from cellshape.scenario import schema as scenario, shipped
from cellshape.studies.montecarlo import load as load_mc

ROOT = Path(__file__).resolve().parent.parent


def test_the_top_level_scenarios_are_the_package_data():
    assert (ROOT / "scenarios").samefile(shipped.directory())
    assert shipped.directory().is_relative_to(Path(cellshape.__file__).resolve().parent)
    assert {"migration", "differentiation", "two_cell_contact", "microtube_snb10",
            "mak2013_snb10"} <= set(shipped.names())


def test_a_shipped_scenario_loads_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)                        # no scenarios/ here
    by_name = scenario.load("migration").to_dict()
    assert by_name == scenario.load("migration.yaml").to_dict()        # not a file here
    assert by_name == scenario.load(ROOT / "scenarios" / "migration.yaml").to_dict()
    assert load_mc("mak2013_snb10").variants.keys() == load_mc(
        ROOT / "scenarios" / "mak2013_snb10.yaml").variants.keys()
    (tmp_path / "migration.yaml").write_text((ROOT / "scenarios" / "two_cell_contact.yaml")
                                             .read_text().replace("name: two_cell_contact",
                                                                  "name: local"))
    assert scenario.load("migration.yaml").name == "local"  # an existing file comes first


def test_the_package_data_covers_every_shipped_file():
    """pyproject's package-data globs name every shipped file (an install copies them; the
    README's `pip install .` check runs the CLI by name outside the clone)."""
    import tomllib
    from fnmatch import fnmatch

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = config["tool"]["setuptools"]["package-data"]
    for path in shipped.directory().glob("*.yaml"):
        rel = f"scenarios/{path.name}"
        assert any(fnmatch(rel, g) for g in globs["cellshape"]), rel
