site_name: mecanum-sim
site_description: >-
  Path tracking of an omni-directional (Mecanum) robot in MuJoCo contact physics, as an evaluation
  environment: the MPC and ANFIS-MPC of Pang et al. (2021), a Gymnasium task suite, ensembles over seeds.
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: true

# docs/ also holds the build's helpers and the raw result store (1.7 MB of JSON Lines, read by
# `mecanum-sim compare --resume`, not by readers); the other result files are linked from the pages.
exclude_docs: |
  gen_cli.py
  griffe_roles.py
  results/compare_store.jsonl

# A page missing from the nav is reported by tests/test_docs.py (naming it); links and anchors fail here.
validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.suggest
    - toc.follow
  palette:
    - scheme: default
      toggle: {icon: material/weather-night, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/weather-sunny, name: Light mode}

hooks:
  - docs/gen_cli.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              ignore_init_summary: true
              # Types live in the signatures' annotations; many Args entries document unannotated
              # duck-typed parameters (env, engine, store) on purpose.
              warn_missing_types: false
              # One Args entry documents three parameters at once (task/metrics.py compute_metrics:
              # "dl, dl_signed, dphi"); turn this back on once it is split.
              warn_unknown_params: false
            extensions:
              - docs/griffe_roles.py:RestHabits
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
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
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - The task suite: tasks.md
      - Evaluating your controller: evaluate.md
      - The push: push.md
      - Sensors and estimation: sensing.md
      - The controllers: controllers.md
      - The MPC in depth: mpc.md
      - The ANFIS in depth: anfis.md
      - Many rollouts (engine, store): runs.md
      - Tuning: tuning.md
      - "Verdicts: Holm-corrected comparisons": verdicts.md
      - Recordings and video: recordings.md
  - Results:
      - results.md
      - "Full table: compare": results/compare.md
      - "Full table: ANFIS labelled in MuJoCo": results/compare_anfis_mujoco.md
      - "Full table: leaderboard": results/leaderboard.md
      - "Full table: leaderboard, fresh seeds": results/leaderboard_fresh.md
      - "Verdicts: paper paths": results/verdicts_paper.md
      - "Verdicts: fresh seeds": results/verdicts_paper_fresh.md
      - "Verdicts: adaptive q on a tuned MPC": results/verdicts_adaptive.md
      - "Verdicts: adaptive q, fresh seeds": results/verdicts_adaptive_fresh.md
      - "Verdicts: held-out paths": results/verdicts_held_out.md
      - "Verdicts: dead reckoning": results/verdicts_dead_reckoning.md
      - "Verdicts: dead reckoning, fresh seeds": results/verdicts_dead_reckoning_fresh.md
      - "Verdicts: best fixed q selection": results/verdicts_selection.md
      - "Verdicts: best fixed q selection, fresh seeds": results/verdicts_selection_fresh.md
      - Benchmarks: benchmarks.md
  - Reference:
      - CLI: cli.md
      - API:
          - api/index.md
          - Task (env, suite, paths): api/task.md
          - Runs (runner, agents, evaluate, tune, verdicts): api/runs.md
          - Statistics and result store: api/stats.md
          - Physics (robot, push, backends): api/physics.md
          - Sensing: api/sensing.md
          - Recording: api/io.md
          - Registries and errors: api/registry.md
          - Controllers: api/controllers.md
          - MPC: api/mpc.md
          - ANFIS and ANFIS-MPC: api/anfis.md
  - Development:
      - Architecture: ARCHITECTURE.md
      - Extending it: extending.md
      - Known limits: limits.md
      - Changelog: changelog.md
