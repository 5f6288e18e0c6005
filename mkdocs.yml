site_name: teleadapt
site_description: Adaptive bilateral teleoperation of manipulators with uncertain kinematics and dynamics
repo_url: https://github.com/teleadapt/teleadapt
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Guide:
      - The paper's studies: guide/studies.md
      - Your own robot: guide/own-robot.md
      - Your own controller: guide/own-controller.md
      - Published arms: published-arms.md
      - Over a network: guide/network.md
      - MuJoCo and contact: guide/mujoco.md
      - The playground: guide/playground.md
      - Sweeps: guide/sweeps.md
      - Models, controllers and engines: guide/models-and-engines.md
  - Reference:
      - Command line: reference/cli.md
      - Python API: reference/python.md
  - Background:
      - Paper errata: paper-errata.md
      - Delay: delay.md
      - Architecture: architecture.md
      - Benchmarks: benchmarks.md
hooks:
  - docs/hooks/reference.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            heading_level: 2
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
exclude_docs: |
  hooks/
