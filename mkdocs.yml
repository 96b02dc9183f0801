site_name: dyngrasp
site_description: Dynamic grasping without slowing down — MuJoCo Gymnasium environments, an FT-CDDP expert planner and residual RL
docs_dir: docs
strict: true
validation:
  links:
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
extra_javascript:
  - javascripts/mathjax.js
  - javascripts/mathjax/tex-chtml.js  # MathJax 3.2.2, vendored: the math renders offline (SOURCE.txt there)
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
            members_order: source
exclude_docs: |
  results/*_table.md
  results/history/*.md
not_in_nav: |
  results/*.md
nav:
  - Home: index.md
  - Architecture: architecture.md
  - Environments: environments.md
  - Model: model.md
  - Solver: solver.md
  - Expert: expert.md
  - Datasets: datasets.md
  - Training: training.md
  - Scale-out (Ray): scale-out.md
  - Reliability: reliability.md
  - Benchmarks:
      - benchmarks/index.md
      - Environments: benchmarks/environments.md
      - Solver and plans: benchmarks/solver.md
      - Expert: benchmarks/expert.md
      - Residual RL: benchmarks/residual.md
  - API reference:
      - dyngrasp_env: reference/dyngrasp_env.md
      - dyngrasp_eval: reference/dyngrasp_eval.md
      - expert.model: reference/expert_model.md
      - expert.solver: reference/expert_solver.md
      - expert.ocp: reference/expert_ocp.md
      - expert.plan: reference/expert_plan.md
      - expert.policy: reference/expert_policy.md
      - expert.estimation: reference/expert_estimation.md
      - expert runs and datasets: reference/expert_runs.md
      - training: reference/training.md
      - dyngrasp (CLI): reference/dyngrasp_cli.md
  - Notes:
      - notes/index.md
      - 2026-12-13 Env definitions: notes/2026-12-13-scene-and-rewards.md
      - 2026-12-25 Plans that MuJoCo follows: notes/2026-12-25-plans-that-mujoco-follows.md
      - 2026-12-25 The flight plan re-planned at the strike: notes/2026-12-25-strike-replan.md
      - 2026-12-25 FT-CDDP speed: notes/2026-12-25-ftcddp-speed.md
      - 2026-12-21 FT-CDDP, interior point: notes/2026-12-21-ftcddp-interior-point.md
      - 2026-12-13 FT-CDDP, test problems: notes/2026-12-13-ftcddp-test-problems.md
      - 2026-12-13 FT-CDDP, polish and continuation: notes/2026-12-13-ftcddp-polish-and-continuation.md
      - 2026-12-13 FT-CDDP, the AL loop: notes/2026-12-13-ftcddp-augmented-lagrangian.md
      - 2026-12-13 Expert, strike and landing: notes/2026-12-13-expert-strike-and-landing.md
      - 2026-12-14 Expert, gains: notes/2026-12-14-expert-tuning.md
      - 2026-12-22 Expert, state estimation: notes/2026-12-22-state-estimation.md
      - 2026-12-14 Expert, planner in the loop: notes/2026-12-14-expert-replanning-and-feedback-gains.md
      - 2026-12-13 Residual RL, phase gate: notes/2026-12-13-residual-rl-phase-gate.md
      - 2026-12-14 Residual RL, exploration and drift: notes/2026-12-14-residual-rl-exploration-and-drift.md
