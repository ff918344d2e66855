site_name: halfquad_gym
site_description: Reinforcement learning and classical control on the Quanser Aero half-quadrotor
repo_name: halfquad_gym
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The environment: environment.md
  - Baselines and the scorecard: baselines.md
  - "Beyond the lab's specs": comparison.md
  - Training: training.md
  - Identification and calibration: identification.md
  - On the real Aero: hardware.md
  - On an Aero 2: on-an-aero2.md
  - "Benchmarks: speed": benchmarks.md
  - Project layout: layout.md
  - API reference: api.md
  - Changelog: changelog.md
exclude_docs: |
  *.py
not_in_nav: |
  /compare/
  /aero2/
  /ideal/
  /lab/
  /randomized/
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            extensions:
              - docs/sphinx_roles.py  # the docstrings' Sphinx roles as links (a Griffe extension)
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.snippets:  # the tables of the generated scorecards (docs/regenerate.sh), included where quoted
      base_path: [docs]
      check_paths: true
validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
