"""One exception family: everything cellshape raises on purpose derives from CellshapeError."""
import ast
from pathlib import Path

import cellshape
from cellshape.support import errors

PACKAGE = Path(cellshape.__file__).parent


def test_every_error_class_of_the_package_derives_from_cellshape_error():
    for path in PACKAGE.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef) and (node.name.endswith("Error")):
                assert node.name in errors.__all__ or path.name == "errors.py", (
                    f"{path.name}: {node.name} is defined outside cellshape.support.errors")
    for name in errors.__all__:
        obj = getattr(errors, name)
        if isinstance(obj, type) and name.endswith("Error"):
            assert issubclass(obj, errors.CellshapeError), name
            assert getattr(cellshape, name) is obj


def test_exit_codes_distinguish_bad_input_from_a_failed_run_and_an_unusable_directory():
    assert errors.ScenarioError.exit_code == 2
    assert errors.SimulationError.exit_code == errors.SolverError.exit_code == 1
    assert errors.OutputError.exit_code == 3
    assert errors.OutputConflictError.exit_code == 2        # choose another --out
    assert issubclass(errors.OutputConflictError, errors.OutputError)
    message = str(errors.ScenarioError("a.yaml", "cells[0].E_c", "a number > 0", -1))
    assert message == "a.yaml: cells[0].E_c: expected a number > 0, got -1"
    assert str(errors.OutputError("out/x", "disk full")) == "out/x: disk full"
