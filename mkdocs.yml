site_name: cellshape
site_description: Cell-shape evolution during migration and microchannel transit (Peng, Vermolen & Weihs 2021)
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

exclude_docs: |
  hooks.py
  griffe_docstrings.py
  dask/

hooks:
  - docs/hooks.py

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            extensions: [docs/griffe_docstrings.py:ProseItems]
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to:
      - Channels: howto/channels.md
      - Monte Carlo, sweeps, sensitivity: howto/montecarlo.md
      - Calibration (ABC-SMC): howto/calibration.md
      - ParaView export: howto/paraview.md
      - The Python API: howto/python-api.md
  - The model: model.md
  - Code map: code-map.md
  - Usage: usage.md
  - Reference:
      - Scenario keys: reference/scenario-keys.md
      - Monte Carlo file: reference/montecarlo-file.md
      - Output files and columns: reference/outputs.md
      - Python API: reference/api.md
  - Decisions:
      - The model: decisions/model.md
      - Transit observation: decisions/transit.md
      - The documentation site: decisions/docs-site.md
      - Figures: decisions/figures.md
      - The fused cell step: decisions/cell-step.md
      - Forces and contact of many cells: decisions/forces_contact_many_cells.md
      - Wall friction: decisions/wall-friction.md
      - Calibration: decisions/calibration.md
      - The package's layers: decisions/architecture.md
      - Field solvers: decisions/field-solvers.md
      - The triangular solves: decisions/factorisation.md
      - The substrate's time step: decisions/substrate-scheme.md
  - Performance: performance.md
  - Run directory: run-directory.md
  - Guarantees: guarantees.md
  - Resource limits: limits.md
