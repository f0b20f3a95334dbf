site_name: ROVTrack
site_description: A Gymnasium BlueROV2 tracking environment, the predefined-time fuzzy SMC of Vo et al. (2025), its baselines and learned policies
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow

markdown_extensions:
  - admonition
  - attr_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

hooks:
  - docs/hooks.py

exclude_docs: |
  hooks.py

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            # The docstrings group parameters that share a meaning ("tcs, tcr: ..."); griffe reads the group
            # as one name and would warn.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            separate_signature: true
            filters: ["!^_"]

# One entry per page; a helper adding a page adds one line in its section.
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorial: tutorials/quickstart.md
  - User guide:
      - Environment: environment.md
      - Model: model.md
      - Controllers: controllers.md
      - Learned policies: learned.md
      - Evaluation and benchmark: evaluation.md
      - Reference suite: reference-suite.md
      - Ocean and navigation: ocean.md
      - Reliability: reliability.md
      - Errors and limits: errors.md
      - Performance: performance.md
  - Results:
      - results/index.md
      - Paper reproduction: results/paper.md
      - Learned policies: results/learned.md
      - Learned policies, realistic navigation: results/learned-ocean-nav.md
      - Robustness study: results/robustness.md
      - Benchmark: results/benchmark.md
  - Design:
      - Architecture: architecture.md
  - API reference:
      - rov_gym: api/rov_gym.md
      - agents: api/agents.md
      - evaluate: api/evaluate.md
      - train: api/train.md
