# The documentation site: `make docs` (mkdocs build --strict: a warning fails the build); `make test` builds it too.
site_name: optnav
site_description: Navigation of Ackermann-steered robots between crop rows — Mwitta & Rains (2024) reproduced and extended
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy, search.highlight]
  palette:
    primary: green
plugins:
  - search
  - gen-files:
      scripts: [docs/gen_pages.py]
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
validation:
  links:
    not_found: warn
    absolute_links: info
    unrecognized_links: info
  omitted_files: info
nav:
  - Home: index.md
  - Tutorial:
      - tutorial/index.md
      - First run: tutorial/first-run.md
      - Reading the outputs: tutorial/outputs.md
      - Your own controller: tutorial/controller.md
      - A sweep: tutorial/sweep.md
      - Tuning: tutorial/tune.md
      - Gymnasium: tutorial/gymnasium.md
      - Training the U-Net: tutorial/train-unet.md
  - User guide:
      - guide/index.md
      - Scenarios: guide/scenarios.md
      - Every key: guide/keys.md
      - Simulator and error sources: guide/simulator.md
      - Navigators: guide/navigators.md
      - Controller plug-ins: guide/plugins.md
      - Perception: guide/perception.md
      - MPC trackers: guide/mpc.md
      - Sweeps: guide/sweeps.md
      - Tuning: guide/tuning.md
      - Gymnasium environment: guide/gymnasium.md
      - Reinforcement learning: guide/rl.md
      - ROS bags and MCAP: guide/ros.md
      - Library use: guide/library.md
      - The paper's measure: guide/measures.md
      - Outputs: guide/outputs.md
      - Metrics glossary: guide/metrics.md
      - Command line: guide/cli.md
      - Bad data and bad input: guide/robustness.md
      - What differs from the paper: guide/differences.md
      - Calibration: guide/calibration.md
  - Architecture: architecture.md
  - Results:
      - results/index.md
      - Paper reproduction: results/reproduce_paper.md
      - Field calibration: results/calibrate_field.md
      - Hybrid predicted from the field set: results/calibrate_field_hybrid.md
      - The hybrid's missing mechanism: results/hybrid_mechanisms.md
      - Rankings across the field set: results/field_set_rankings.md
      - Error budget, paper-gps: results/error_budget_paper-gps.md
      - Error budget, paper-vision: results/error_budget_paper-vision.md
      - Error budget, paper-hybrid: results/error_budget_paper-hybrid.md
      - Sensitivity (Sobol): results/sensitivity.md
      - Field-best comparison: results/field-best/comparison.md
      - Field-best components: results/field-best-components/components.md
      - Local planners (full field): results/local-planners-full/comparison.md
      - Local planners (reduced field): results/local-planners/comparison.md
      - Local planners (linear actuator): results/local-planners-linear/comparison.md
      - Field-best on the field set: results/field-best-fieldset-full/comparison.md
      - Field-best components on the field set: results/field-best-fieldset-components/components.md
      - Local planners on the field set: results/local-planners-fieldset/comparison.md
      - RL evaluation: results/rl/evaluation.md
      - Bad-input campaign: results/bad_input_campaign.md
  - API reference: reference/index.md
  - Changelog: changelog.md
  - Research notes: notes/index.md
