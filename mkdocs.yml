site_name: sync_formation_env
site_description: PettingZoo benchmark of differential-drive robots keeping a time-varying formation, with the synchronous controller as baseline
docs_dir: docs
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
nav:
  - Home: index.md
  - Environment:
      - "The MDP and settings": environment.md
      - Robustness options: environment-options.md
      - Vectorised training API: vectorised.md
  - Tasks: tasks.md
  - Baseline:
      - The synchronous controller: baseline.md
      - How the law is realised: baseline-design.md
      - Every realisation and gain preset: baseline-realisations.md
      - The default law on every preset: baseline-presets.md
      - "The large preset": baseline-large.md
  - Leaderboard:
      - Table, protocol, reproduction: leaderboard.md
      - Findings and the final split: leaderboard-findings.md
      - Formation under disturbance: formation.md
      - Submit your own policy: submit.md
  - Learners:
      - Learners and grids: learners.md
      - Training on a task: rl.md
      - MAPPO: mappo.md
      - Grids and sweeps on Ray: ray.md
  - Studies:
      - Synchronisation: synchronisation.md
      - "Synchronisation: the cascade laws": synchronisation-cascade.md
      - "Synchronisation: the analysis": synchronisation-analysis.md
      - The oracle: oracle.md
      - The error profile: error-profile.md
      - The termination trap: tasks-termination.md
      - The residual experiment: residual-experiment.md
  - Performance: performance.md
  - Command-line scripts: cli.md
  - Development: development.md
  - API reference: api.md
  - Results:
      - Leaderboard table: results/leaderboard.md
      - Acceptance grid table: results/acceptance/leaderboard.md
      - "Budget grid table (20 M robot-steps)": results/budget/leaderboard.md
      - "Shaping grid table (potential-based shaping)": results/shaping/leaderboard.md
      - "Procedural grid table (MAPPO on drawn formations)": results/procedural/leaderboard.md
      - "Robust grid table (MAPPO on mismatch, noisy, slippery)": results/robust/leaderboard.md
      - "Formation grid table": results/formation/leaderboard/leaderboard.md
      - "The sealed final split": results/final/final.md
      - "Formation sweep (velocity task)": results/formation/sweep_vel/summary.md
      - "Formation sweep (torque task)": results/formation/sweep_torque/summary.md
      - "Residual experiment (a)": results/residual_experiment.md
      - "Residual experiment (b), held 10 steps": results/residual_experiment_hold10.md
      - "Residual experiment (c), held 10 steps, 20 M": results/residual_experiment_hold10_20M.md
      - "Re-run of (b) through Tune": results/residual_experiment_hold10_tune_rerun.md
      - "Residual model (c) on unseen seeds": results/shipped_model_unseen_seeds.md
      - Synchronisation study summary: results/sync_study/summary.md
      - "Synchronisation study: neighbour weight, own gain held": results/sync_study_neighbour_weight/summary.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
