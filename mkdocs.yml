# The documentation site: `pip install ".[docs]" && mkdocs build --strict` (into site/).
# The pages are docs/*.md (rendered from docs/src/ by `python -m tools.render_docs`), the
# README as the home page, the notebooks (executed during the build) and the API
# reference, one page per module of pavedesign; tools/docs_site.py generates the home
# page, the notebook and API pages and the navigation.
site_name: pavedesign
site_description: Control design for the hydraulic load system of an accelerated pavement testing machine
docs_dir: docs
site_dir: site
exclude_docs: |
  src/
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
plugins:
  - search
  - gen-files:
      scripts:
        - tools/docs_site.py
  - literate-nav:
      nav_file: SUMMARY.md
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: !ENV [PAVEDESIGN_DOCS_EXECUTE, true]
      allow_errors: false
      kernel_name: python3
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            # the docstrings' reST roles and math as Markdown (inline $..$, $$ blocks)
            extensions:
              - tools/griffe_rst.py:RstToMarkdown
            docstring_style: numpy
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            members_order: source
            show_if_no_docstring: false
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_submodules: false
            heading_level: 2
# MathJax draws the math (pymdownx.arithmatex) in the browser.
extra_javascript:
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
