# avtflock's documentation site: `make docs` builds it into site/ (mkdocs build --strict).
# Pages are docs/*.md; the README, the tutorial pages (from docs/tutorials/*.py) and the
# public-API page are generated at build time by docs/hooks/pages.py.
site_name: avtflock
site_description: >-
  Multi-robot flocking with GPS-denied robots: Adaptive Value Tracking, multilateration and
  Olfati-Saber flocking on unicycles.
site_url: ""
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false   # site/ opens from the file system as well as from a server

exclude_docs: |
  hooks/

hooks:
  - docs/hooks/pages.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  font: false               # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: Light mode

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            extensions:
              - docs/hooks/griffe_rst.py:RstToMarkdown
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_if_no_docstring: false
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The paper's experiment: paper.md
  - Writing a scenario: scenarios.md
  - Estimators and the bounds: estimators.md
  - "Real data: replay": real-data.md
  - Sweeps and Dask: sweeps.md
  - Seeing a run: seeing-a-run.md
  - "Stepping a run, robot, RL": stepping.md
  - Tutorials:
      - tutorials/index.md
      - tutorials/01_paper.md
      - tutorials/02_change_a_scenario.md
      - tutorials/03_estimators.md
      - tutorials/04_replay_real_data.md
  - How to extend: extending.md
  - API reference:
      - reference/api.md
      - "Modules: sim": reference/sim.md
      - "Modules: io": reference/io.md
      - "Modules: estimation": reference/estimation.md
      - "Modules: experiments": reference/experiments.md
      - "Modules: model and sensing": reference/model.md
      - "Modules: onboard": reference/onboard.md
      - "Modules: viz": reference/viz.md
      - "Modules: envs": reference/envs.md
  - README: readme.md
