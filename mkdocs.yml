site_name: rrr3jax
site_description: >-
  Screw-theory kinematics and closed-chain dynamics of the planar 3RRR parallel robot, in JAX
docs_dir: docs
site_dir: site
strict: true
validation:
  anchors: warn
  unrecognized_links: warn

# docs/hooks.py generates the config and command-line references, the table of status
# codes and the packaged robots' TOML from the code at build time; it is not a page.
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
  __pycache__/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: light mode

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Tutorials:
      - Simulate and animate: tutorials/simulate-and-animate.md
      - Sweep gains over a grid: tutorials/sweep-gains.md
      - Tune gains: tutorials/tune-gains.md
      - Identify inertias: tutorials/identify-inertias.md
      - Reproduce the paper: tutorials/reproduce-paper.md
      - Export to MuJoCo: tutorials/export-mujoco.md
  - Reference:
      - Configuration files: reference/config.md
      - Command line: reference/cli.md
      - API:
          - Robots, configs and parameters: reference/api/robots.md
          - Screws and kinematics: reference/api/kinematics.md
          - Dynamics models: reference/api/dynamics.md
          - Controllers: reference/api/controllers.md
          - Integrators: reference/api/integrators.md
          - Simulation: reference/api/simulate.md
          - Sweeps: reference/api/sweep.md
          - Tuning: reference/api/tune.md
          - Identification: reference/api/identify.md
          - MuJoCo export and the reproduction: reference/api/export.md
  - Performance: performance.md
  - Validation: validation.md
  - Architecture: ARCHITECTURE.md
  - Development: development.md

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_signature_annotations: false
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_if_no_docstring: false
            docstring_section_style: list
