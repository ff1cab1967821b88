site_name: caresser-gym
site_description: >-
  The CARESSER framework as a Python toolkit: a Gymnasium environment, the GOAL simulator,
  JAX MCE-IRL and the IRL-versus-RL benchmark.
repo_name: caresser-gym
strict: true
exclude_docs: |
  _hooks/
  study/sweep/
hooks:
  - docs/_hooks/reference.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # The docstrings document related parameters together ("n_levels, max_attempts:
            # ..."), and types live in the signatures' annotations.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_submodules: true
            show_source: false
            show_root_heading: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  # Sections of README.md and the whole of irl/README.md, included where the site needs them
  # (one source for each text).
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
nav:
  - Home: index.md
  - User guide:
      - A short tour: guide/tour.md
      - The command line: guide/cli.md
      - Run directories: guide/run-directories.md
      - Data formats: guide/formats.md
      - Sweeps: guide/sweeps.md
      - The session app: guide/app.md
      - Gymnasium, SB3, Minari, JAX: guide/ecosystem.md
      - The irl package: guide/irl.md
  - Results:
      - The virtual study: results/study.md
      - Personas: results/personas.md
      - IRL versus RL (v1.0.0): results/irl-vs-rl.md
      - Bring your own learner: results/learners.md
      - "IRL versus RL: every table": irl-vs-rl-benchmark.md
      - Speed: results/speed.md
      - "Learning when to assist": results/timing.md
      - "Adapting the exercise": results/exercise-adaptation.md
  - Design:
      - Departures from the paper: design/departures.md
      - Package layout: design/layout.md
      - "Learning when to assist": design/timing.md
      - "Adapting the exercise": design/exercise-adaptation.md
# The API reference section is added by docs/_hooks/reference.py (its one list of packages).
