# The armnav documentation. Build it (offline) from the repository root:
#   mkdocs build --strict          (writes site/; `mkdocs serve` for a live preview)
# tests/test_docs.py builds it the same way in the test suite, so CI fails on any warning.
site_name: armnav
site_description: Navigate planar n-link revolute arms through ordered landmarks with switched Lyapunov-based (LbCS) controllers
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false            # no Google Fonts: the build and the site need no network
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    scheme: default

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 3
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true
            show_symbol_type_heading: true
            filters: ["!^_"]

# Generators (scenario keys, command-line options, API pages) and the gallery runner.
hooks:
  - docs/hooks/armnav_docs.py

exclude_docs: |
  /hooks/
  /MATH.md

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Scenario files: scenario-file.md
  - Command line: command-line.md
  - Guides:
      - Speed limits, obstacles, attractor: beyond-the-paper.md
      - Sweeps and tuning: sweeps-and-tuning.md
      - Planning: planning.md
      - Viewer and report.html: viewer.md
      - Animations and exports: animations-and-exports.md
      - Physics (MuJoCo): physics.md
      - Comparison with other methods: compare.md
      - Adding a term to L_p: adding-a-term.md
  - How it works: how-it-works.md
  - Architecture: architecture.md
  - Gallery:
      - gallery/index.md
      # the hook appends one page per examples/*.py script here
  - Performance: performance.md
  - API reference: api.md
