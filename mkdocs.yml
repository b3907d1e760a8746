site_name: tocopt
site_description: Time-optimal point-to-point motions for robot arms
docs_dir: docs
strict: true
exclude_docs: |
  /hooks/
hooks:
  - docs/hooks/cli_help.py

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/hooks/sphinx_roles.py:SphinxRoles
            filters: ["!^_"]
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guide:
      - What is enforced: guide/enforced.md
      - Problems: guide/problems.md
      - Integration: guide/integration.md
      - Starts and local optima: guide/starts.md
      - Obstacles: guide/obstacles.md
      - Batch runs: guide/batch.md
      - Run it on an arm: guide/arm.md
  - Safety: safety.md
  - CLI reference: cli.md
  - API reference: api.md
  - Benchmarks: benchmarks.md

validation:
  anchors: warn
  unrecognized_links: warn
