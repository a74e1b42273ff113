# The documentation site: `mkdocs serve` (live preview) or `mkdocs build --strict` (CI).
# Tutorials and the gallery are executed while the site builds (markdown-exec): a failing
# block is a warning, and --strict turns it into a failed build.
site_name: arftc
site_description: Adaptive robust fault-tolerant control of uncertain nonlinear systems (CasADi)
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  font: false  # no web fonts: the site works offline
  palette:
    primary: blue grey
exclude_docs: |
  hooks/
hooks:
  - docs/hooks/exec_env.py
plugins:
  - search
  - markdown-exec
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Your own plant in ten minutes: tutorials/own-plant.md
      - Faults, onsets and repairs: tutorials/faults.md
      - A Monte Carlo campaign: tutorials/campaign.md
      - Tuning and a fair comparison: tutorials/tuning.md
      - The step-wise controller in a sampled loop: tutorials/stepwise.md
  - Gallery: gallery.md
  - HTML reports: reports.md
  - Guides:
      - Does my design satisfy the theorem?: check.md
      - Scenario files: scenarios.md
      - Campaigns: campaigns.md
      - Tuning: tuning.md
      - Comparison protocol: comparison.md
      - Step-wise controller: stepwise.md
      - Deployment (sampling, limits, noise, delay): deployment.md
      - Performance: performance.md
  - Studies:
      - Ablations: ablations.md
      - Baselines: baselines.md
      - Endurance: endurance.md
  - The paper:
      - Paper map: paper-map.md
      - Readings: readings.md
  - API reference:
      - Overview: api/index.md
      - Plant, faults, references: api/plant.md
      - Controllers and blocks: api/controllers.md
      - Simulation and results: api/simulate.md
      - Plots and reports: api/plots.md
      - Campaigns and tuning: api/campaign.md
  - Project:
      - Mutation report: mutation-report.md
