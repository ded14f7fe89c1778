# The documentation site: `docs/build.sh` (fetches the pinned KaTeX, then `mkdocs build --strict`).
site_name: tetherbar
site_description: >-
  A rigid bar carried by two quadrotors on cables: the model, the Pereira-Dimarogonas
  pose-tracking controller and its closed-loop simulation.
copyright: Copyright &copy; 2026 The tetherbar developers (MIT licence)
docs_dir: docs
# under build/, which git ignores
site_dir: build/site
strict: true
# not pages: the build's own machinery
exclude_docs: |
  build.sh
  hooks/

theme:
  name: material
  # no Google Fonts: the site must work offline (the system's fonts are used)
  font: false
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.highlight
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      toggle:
        icon: material/weather-night
        name: Dark mode
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      toggle:
        icon: material/weather-sunny
        name: Light mode

hooks:
  # docs/cli.md from `tetherbar <command> --help`; the KaTeX files fetched by docs/build.sh;
  # the tutorials run, their figures added to the site
  - docs/hooks/build_hooks.py

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  # the tutorials' pages show their scripts' sections (docs/tutorials/)
  - pymdownx.snippets:
      base_path: [docs/tutorials]
      check_paths: true

# KaTeX, served from the site itself (docs/hooks/build_hooks.py adds assets/katex/)
extra_css:
  - assets/katex/katex.min.css
extra_javascript:
  - assets/katex/katex.min.js
  - assets/katex/contrib/auto-render.min.js
  - javascripts/katex-render.js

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
            show_root_full_path: true
            heading_level: 1
            members_order: source
            show_submodules: false
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - tutorials/index.md
      - 1. Reproduce the paper: tutorials/01_reproduce_the_paper.md
      - 2. Your own reference: tutorials/02_your_own_reference.md
      - 3. Tune the gains: tutorials/03_tune_the_gains.md
      - 4. Map a region: tutorials/04_map_a_region.md
      - 5. The controller in C: tutorials/05_export_to_c.md
  - The theory:
      - The mathematics: theory.md
      - Notation: notation.md
  - Scenario files: scenario-files.md
  - The command line: cli.md
  - How far can you trust it: trust.md
  - Robustness and baselines: robustness.md
  - Sweeps: sweeps.md
  - The tension map: tension-map.md
  - Certified taut cables: certificate.md
  - Rigid vehicles: rigid-vehicles.md
  - Rigid vehicles on MuJoCo and RotorPy: independent-engines.md
  - The controller as C: c-export.md
  - Speed: speed.md
  - Reliability: reliability.md
  - Developing: develop.md
  - API reference:
      - api/index.md
      - tetherbar: api/tetherbar.md
      - tetherbar.params: api/params.md
      - tetherbar.state: api/state.md
      - tetherbar.symbolic: api/symbolic.md
      - tetherbar.model: api/model.md
      - tetherbar.transforms: api/transforms.md
      - tetherbar.reference: api/reference.md
      - tetherbar.control: api/control.md
      - tetherbar.sim: api/sim.md
      - tetherbar.config: api/scenario.md
      - tetherbar.results: api/results.md
      - tetherbar.paper: api/paper.md
      - tetherbar.analysis: api/analysis.md
      - tetherbar.sweeps: api/sweeps.md
      - tetherbar.viz: api/viz.md
      - tetherbar.export: api/export.md
      - tetherbar.crosscheck: api/crosscheck.md
      - tetherbar.cli: api/cli.md
