site_name: nmpc
site_description: Nonlinear model predictive control on CasADi
docs_dir: docs
exclude_docs: |
  hooks.py
not_in_nav: |
  gallery/*.md
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    primary: indigo
hooks:
  - docs/hooks.py
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [build/docs-src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_if_no_docstring: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_symbol_type_heading: true
            show_signature_annotations: false
            separate_signature: true
            show_labels: false
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - The problem DSL: guide/dsl.md
      - Transcriptions: guide/transcriptions.md
      - Solvers and speed: guide/solvers.md
      - MPC and closed loops: guide/mpc.md
      - MuJoCo simulations: guide/sims.md
      - The benchmark: guide/benchmarks.md
      - Exact methods: guide/exact.md
  - Gallery: gallery/index.md
  - API reference:
      - nmpc: reference/nmpc.md
      - nmpc.ocp: reference/nmpc.ocp.md
      - nmpc.transcription: reference/nmpc.transcription.md
      - nmpc.mpc: reference/nmpc.mpc.md
      - nmpc.sims: reference/nmpc.sims.md
      - nmpc.benchmarks: reference/nmpc.benchmarks.md
  - Standard problems: problems.md
  - Performance: performance/index.md
  - About these docs: about.md
