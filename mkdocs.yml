site_name: depth_design
site_description: Control design for the depth loop of an underwater vehicle — plant, saturated PID, Kalman filter, loop analysis.
repo_name: depth_design
docs_dir: docs
strict: true

theme:
  name: material
  font: false  # the system fonts: the site loads nothing from elsewhere
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo

extra_css:
  - assets/extra.css

exclude_docs: |
  hooks.py

hooks:
  - docs/hooks.py

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false
      cache: false
      include_source: false
      ignore_h1_titles: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            members_order: source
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
  - Getting started: index.md
  - How the package is built: architecture.md
  - The model and its assumptions: model.md
  - A real vehicle, REMUS 100: vehicle.md
  - Identification from trial logs: identification.md
  - The discrete algorithm: algorithm.md
  - Configuration reference: reference/configuration.md
  - CLI reference: reference/cli.md
  - The loop-shaping report: report.md
  - Tuning, cascade and LQI: tuning.md
  - Sensor faults, and many runs at once: faults.md
  - Use it as a CI gate: ci-gate.md
  - Worst-case margins and the robust gate: robust.md
  - Gain scheduling: scheduling.md
  - From design to vehicle, the exported controller: export.md
