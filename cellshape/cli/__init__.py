"""The `cellshape` command: check | run | status | plot | animate | montecarlo | sensitivity |
calibrate | validate | bench (`program.main`; the options: `parser`; the commands:
`runcommands`, `studycommands`)."""
from .program import console, main

__all__ = ["console", "main"]
