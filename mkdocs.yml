site_name: mixed-traffic
site_description: An open benchmark for reinforcement learning among modelled human drivers.
repo_name: mixed-traffic
docs_dir: docs
site_dir: build/site
strict: true

nav:
  - Getting started: index.md
  - The model: model.md
  - The envs: env.md
  - Many envs at once: vector.md
  - Scenarios: scenarios.md
  - Drivers and fitting: drivers.md
  - Baselines and results: baselines.md
  - "The paper's claim, measured": results.md
  - Training runs: training.md
  - The benchmark: benchmark.md
  - Reproducibility: reproducibility.md
  - Performance: performance.md
  - Architecture: architecture.md
  - API reference: api.md

theme:
  name: material
  font: false  # the system's fonts: the site loads nothing from the network
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow

validation:
  nav:
    omitted_files: warn
    not_found: warn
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
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences

hooks:
  - docs/hooks/mathml.py  # the math as MathML at build time: no script, no network

exclude_docs: |
  /hooks/

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_if_no_docstring: false
            filters: ["!^_"]

not_in_nav: |
  /results/**
