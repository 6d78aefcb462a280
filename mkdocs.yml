# `make docs` builds the site of docs/ into site/ with `mkdocs build --strict` (a warning fails
# it); the API reference is rendered from the docstrings by mkdocstrings, MODEL from
# modelgen/MODEL.md itself (docs/model.md includes it).
site_name: coopctl
site_description: Cooperative adaptive control of nonholonomic mobile manipulators
docs_dir: docs
site_dir: site
strict: true
theme: readthedocs
nav:
  - Home: index.md
  - Install: install.md
  - User guide:
      - python -m modelgen: guide/generate.md
      - coopctl run: guide/run.md
      - coopctl compare: guide/compare.md
      - coopctl sweep: guide/sweep.md
      - coopctl plot: guide/plot.md
      - coopctl info: guide/info.md
      - coopctl mjcf: guide/mjcf.md
      - coopctl export-controller: guide/export-controller.md
      - coopctl check: guide/check.md
      - Scenario files: scenarios.md
      - Your own robot from its URDF: urdf-robots.md
      - The controller on its own: controller.md
      - The controller as C: deploy-c.md
      - The MuJoCo plant: mujoco.md
      - Identification: identification.md
  - Reference:
      - Scenario-file keys: reference/scenario-keys.md
      - Sweep-file keys: reference/sweep-keys.md
      - Robot-file keys: reference/robot-keys.md
      - Python API: api.md
  - MODEL: model.md
  - How it is built:
      - Architecture: architecture.md
      - The closed loop as implemented: implementation.md
  - Validation: validation.md
  - Performance: performance.md
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            inherited_members: true
validation:                        # a broken link or anchor is a warning, so --strict fails on it
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
