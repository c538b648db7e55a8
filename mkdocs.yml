# Documentation site: `pip install -e '.[docs]' && mkdocs build --strict` writes site/;
# `mkdocs serve` previews it at http://127.0.0.1:8000.
site_name: furuta-jax
site_description: Simulate, analyse and tune robust controllers of the rotational (Furuta) pendulum in JAX
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

# The guide pages are the Markdown files in docs/. The benchmarks page renders BENCHMARKS.md (written by
# python -m benchmarks.report) and the tutorial page docs/tutorial.py at build time (docs/_hooks/include.py).
hooks:
  - docs/_hooks/include.py
exclude_docs: |
  _hooks/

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
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # Types are in the signatures; the docstrings give shapes and units in words.
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true

# With --strict, every warning fails the build: a link to a missing page or a missing anchor included.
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

nav:
  - Home: index.md
  - Guides:
      - Tutorial: tutorial.md
      - Install and reproduce the paper: guide/reproduce.md
      - Commands and rig options: guide/commands.md
      - Interrupts, resume and run folders: guide/robustness.md
      - Model, solvers and statuses: guide/model.md
      - Interpretation choices:
          - Summary: guide/interpretation_summary.md
          - Each choice in detail: interpretation.md
      - Batches with vmap: guide/batches.md
      - Your own controller or disturbance: guide/extending.md
      - Stability-region maps:
          - Results: guide/maps_summary.md
          - Running, output, scale: maps.md
          - Growing the region at a torque budget: guide/grow_region.md
      - Torque budget: guide/torque_budget.md
      - "Swing-up: from hanging to upright": guide/swing_up.md
      - Tuning the gains:
          - Results: guide/tuning_summary.md
          - Objective, running, experiments: tuning.md
      - Animation: guide/animation.md
      - Rig presets: presets.md
      - "From the bench and back: identify a rig": guide/bench.md
      - Rig parts with state, backlash: rig.md
      - Export a controller to a rig: guide/export.md
      - A gymnasium environment: guide/environment.md
      - python-control and CSV: guide/interop.md
      - Speed: guide/speed.md
      - Several processes and GPUs: guide/cluster.md
      - Benchmarks: guide/benchmarks.md
      - Package layout: guide/layout.md
      - Input checks: guide/input-checks.md
  - API reference:
      - Overview: api/index.md
      - Model: api/model.md
      - Linear design and observer: api/design.md
      - Controllers and registry: api/controllers.md
      - Disturbances: api/disturbances.md
      - "Rig: actuator, friction, sampling, presets": api/rig.md
      - Export and environments: api/export.md
      - Simulation and results: api/simulation.md
      - Metrics and statuses: api/metrics.md
      - Pytrees: api/pytrees.md
      - Interop: api/interop.md
      - Animation: api/animation.md
      - Maps: api/maps.md
      - Tuning: api/tuning.md
      - Identification: api/identify.md
