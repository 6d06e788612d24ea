"""Layer 1, parameters: the frozen dataclasses that describe a run, each key once with its
default (thesis Table 7.1; docs/model.md section 7), its unit and its range check
(`model`), and the checks themselves (`checks`).  Plain Python: no YAML, no files; the
scenario layer reads YAML into these objects and checks whole scenarios.
"""
