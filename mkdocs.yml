site_name: asami_prob
site_description: A machine learns its own sensor and actuator models from each other, with no ground truth.
repo_name: asami_prob
docs_dir: docs
strict: true
exclude_docs: |
  hooks/
hooks:
  - docs/hooks/sphinx_roles.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow

extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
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
            docstring_style: numpy
            # griffe's docstring-parsing warnings are off: a paragraph inside a Parameters
            # section reads to it as parameters, a slip of the docstring, not a broken link or
            # reference, which the strict build is here to catch.
            docstring_options:
              warnings: false
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: false
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_if_no_docstring: false
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

# Pages other helpers write (docs/engines.md, docs/sweep_file.md, docs/random_machines.md,
# docs/validation.md) join the nav where marked below once they exist.
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - The log format: guide/log-format.md
      - Calibrate your own machine: guide/own-machine.md
      - Judging a fit without ground truth: guide/diagnostics.md
      - Table 1 and the simulated Aibo: guide/table1.md
      - The Kalman-fused variant: guide/kalman.md
      - The particle filter: particle.md
      - Outliers, faults and divergence: guide/faults.md
      - Faults real logs have: fault_suite_new_faults.md
      - Model backends and degree selection: guide/backends.md
      - Domains and the drift option: guide/domains.md
      - Constraints and the offline optimum: guide/constraints.md
      - Sweeps: guide/sweeps.md
      - The sweep file: sweep_file.md
      - Limits and errors: limits.md
      - Speed: guide/speed.md
      - Notebooks: guide/notebooks.md
      - Is my model any good? (validation): validation.md
      - "How far the bands can be trusted (uncertainty)": uncertainty.md
      - What kind of machine is this? (structure): structure.md
      - Random machines: random_machines.md
      - "Random machines: the defaults' report": random_machines_report.md
      - "Several sensors, one state": several_sensors.md
  - Design:
      - Architecture: architecture.md
      - Design notes and tests: guide/design.md
      - "The engines' contract": engines.md
  - API reference:
      - Overview: api/index.md
      - Logs: api/log.md
      - Models and bases: api/models.md
      - Estimators: api/estimators.md
      - Simulators: api/sims.md
      - Evaluation: api/evaluation.md
      - Diagnostics and screening: api/diagnostics.md
      - Saved models and planning: api/io.md
      - Experiments: api/experiments.md
      - Plotting: api/plotting.md
