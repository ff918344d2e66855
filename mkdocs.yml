site_name: halfquad_gym
# the deployer sets SITE_URL to where the site is served; a local build and `mkdocs serve` use the default
site_url: !ENV [SITE_URL, "http://127.0.0.1:8000/"]
site_description: Reinforcement learning and classical control on the Quanser Aero half-quadrotor
repo_name: halfquad_gym
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - toc.integrate
    - content.code.copy
extra_css:
  - stylesheets/extra.css
nav:
  - Home: index.md
  - Tutorials:
      - Your first agent: getting-started.md
      - Your own Aero 2: autotune.md
  - How-to guides:
      - Train, sweep, use the JAX engine: training.md
      - Identify and calibrate: identification.md
      - Run on the real Aero: hardware.md
  - Reference:
      - The environment: environment.md
      - Baselines and the scorecard: baselines.md
      - Command line: cli.md
      - API reference: api/index.md
      - Project layout: layout.md
  - Explanation:
      - "How it works": explanation.md
      - "Beyond the lab's specs": comparison.md
      - "What an Aero 2 changes": on-an-aero2.md
  - Results:
      - Every measured figure: results.md
      - "How training's defaults were chosen": results/training-studies.md
      - "Identification, designs and the device loop": results/identification-and-hardware.md
      - "Speed against Gymnasium": benchmarks.md
  - Changelog: changelog.md
hooks:
  - docs/hooks.py
exclude_docs: |
  *.py
not_in_nav: |
  /api/*.md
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
validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
