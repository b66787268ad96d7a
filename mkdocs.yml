# The documentation site: `mkdocs build --strict` (tests/test_docs_site.py), `mkdocs serve` to
# read it locally. Pages are under docs/; docs/hooks.py fills in the generated tables (the
# settings reference from the config schema, the methods and tasks from the registries).
site_name: coil
site_description: Co-imitation of morphology and behaviour
docs_dir: docs
site_dir: site
# page.html rather than page/index.html: reports such as results/reproduction.md sit beside a
# folder of the same name (its figures and README.md)
use_directory_urls: false
strict: true

# Only the reports and their figures are published: the run artefacts under docs/results (run
# directories, CSV and JSON tables, videos, PDFs, scripts) are not part of the site.
exclude_docs: |
  hooks.py
  __pycache__/
  *.csv
  *.json
  *.mp4
  *.pdf
  *.pt
  *.npz
  *.log
  *.sh
  *.txt
  *.toml
  events.out.tfevents.*
  /results/*/cheetah-2to3/
  /results/*/cheetah-3to2/
  /results/reproduction/cheetah/
  /results/compare/
  /results/humanoid-jog/coil-s0/
  /results/humanoid-jog/sail-s0/

hooks:
  - docs/hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 2
            members_order: source
            filters: ["!^_"]

validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The method: method.md
  - Robots and body files: robots.md
  - Demonstrations: demonstrations.md
  - Training and configuration:
      - Commands, methods and tasks: training.md
      - Settings reference: settings.md
  - Results and reproduction:
      - How to read and regenerate them: results.md
      - Cheetah reproduction: results/reproduction.md
      - Co-adaptation study: results/coadaptation.md
      - Probe study: results/probes.md
      - Box against tried body: results/reproduction/recommendation-evidence.md
      - bf16 hidden layers: results/bf16/README.md
  - Run directories and reliability: run-directories.md
  - Performance: performance.md
  - Architecture: architecture.md
  - API reference: api.md
  - Changelog: changelog.md
