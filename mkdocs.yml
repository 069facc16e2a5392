site_name: ects-wbc
site_description: >-
  Whole-body control for humanoids: the Extended Cooperative Task Space, Gauss's principle in
  closed form and its QP twin.
docs_dir: docs
exclude_docs: |
  gen_figures.py
  hooks/
hooks:
  - docs/hooks/sphinx_roles.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

markdown_extensions:
  - admonition
  - attr_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - ECTS variables and modes: concepts/ects.md
      - "Gauss's principle and the closed form": concepts/gauss.md
      - The QP twin: concepts/qp-twin.md
      - Priorities: concepts/priorities.md
  - Robots: robots.md
  - Simulation: simulation.md
  - Features:
      - Self-collision: features/self-collision.md
      - Centroidal momentum: features/momentum.md
      - Joint limits: features/joint-limits.md
  - Scenarios:
      - scenarios/index.md
      - The scissors task: scenarios/scissors.md
      - Cutter: scenarios/cutter.md
      - Wheel turn: scenarios/wheel.md
      - Bottle opening: scenarios/bottle-open.md
      - Pouring: scenarios/pour.md
      - Box carry: scenarios/box-carry.md
  - Command line: cli.md
  - Outputs, files and exit codes: cli-files.md
  - Writing your own task: custom-tasks.md
  - JSON output: json.md
  - Performance: performance.md
  - The compiled kernel: kernel.md
  - Reliability: reliability.md
  - API reference:
      - api/index.md
      - Model: api/model.md
      - Tasks: api/tasks.md
      - Solvers: api/solvers.md
      - Scheduler: api/scheduler.md
      - Simulation: api/sim.md
      - Robots and scenarios: api/robots-scenarios.md
