site_name: continuumkit
site_description: Modeling, estimation and control of continuum robots in unknown, constrained environments
repo_url: https://github.com/continuumkit/continuumkit
docs_dir: docs
site_dir: site
strict: true
theme:
  name: readthedocs
nav:
  - Home: index.md
  - Design: design.md
  - Methods:
      - Mechanics (arcs, rods, concentric tubes, tendon robots, vine): methods/mechanics.md
      - Jacobian control and magnet localization: methods/jacobian-control.md
      - OGPoE (online learning): methods/ogpoe.md
      - Cable dynamics, observer, disturbance rejection: methods/cable-dynamics.md
      - Segmentation with a kinematic prior: methods/segmentation.md
  - Reproduction: reproduction.md
  - Your own robot: own-robot.md
  - Start-up and the compilation cache: start-up.md
  - Benchmarks: benchmarks.md
  - Benchmark history: benchmark-history.md
  - API reference:
      - geometry: api/geometry.md
      - kinematics: api/kinematics.md
      - control: api/control.md
      - localization: api/localization.md
      - learning: api/learning.md
      - dynamics: api/dynamics.md
      - vision: api/vision.md
      - io, loop, playback: api/io.md
      - sim: api/sim.md
      - experiments and report: api/experiments.md
      - internals (runtime, optim, roots, integrators, padding, savefile): api/internals.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            # house style: shapes and units are written in each description, not as annotations
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
markdown_extensions:
  - toc:
      permalink: true
  - admonition
  # $...$ and $$...$$ in pages and docstrings: rendered to MathML at build time (tools/mkdocs_mathml.py)
  - pymdownx.arithmatex:
      generic: true
hooks:
  - tools/mkdocs_mathml.py
