site_name: pogo
site_description: Experiment orchestrator and results database for RL design of a pogo-stick jumping robot
docs_dir: docs
strict: true

theme:
  name: material
  # No web fonts: the site (and its search) works offline.
  font: false
  features:
    - navigation.tabs
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - search.highlight
    - content.code.copy

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_if_no_docstring: false
            members_order: source
            filters: ["!^_"]

markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Usage:
      - usage/index.md
      - "pogo simulate": usage/simulate.md
      - "pogo run": usage/run.md
      - "pogo sweep": usage/sweep.md
      - "pogo optimum": usage/optimum.md
      - "pogo tune": usage/tune.md
      - "pogo report": usage/report.md
      - "pogo sql": usage/sql.md
      - "pogo config show": usage/config.md
      - "pogo db": usage/db.md
      - "Many machines": usage/cluster.md
  - Configuration: configuration.md
  - Storage: storage.md
  - Physics: physics.md
  - Results:
      - results/index.md
      - Reproducing the paper: results/paper.md
      - TD3: results/td3.md
      - The co-designed command: results/codesign-command.md
      - Learners on an equal budget: results/learners.md
      - Height against energy: results/pareto.md
      - A learned controller: results/control.md
      - Concurrent design: results/codesign.md
      - Regret against budget: results/budget.md
  - Performance: performance.md
  - The study: study.md
  - Architecture:
      - architecture.md
      - Module map and layers: layers.md
  - API:
      - api/index.md
      - "Physics: the simulator": api/physics-simulator.md
      - "Physics: parameters": api/physics-params.md
      - "Physics: outcomes": api/physics-outcomes.md
      - "Control: the task": api/control-task.md
      - "Control: the env": api/control-env.md
      - The design problem: api/problem.md
      - Design spaces: api/design.md
      - Rewards: api/rewards.md
      - The store: api/store.md
      - Orchestration: api/orchestrate.md
      - "The Task protocol": api/core-task.md
      - "The task registry": api/tasks.md
      - "Ground truths": api/core-truth.md
      - "The identity hash": api/core-identity.md
      - "Physics: the control rollout core": api/physics-rollout.md
      - "Report artefacts": api/reports-artifacts.md
