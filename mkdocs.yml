site_name: harpy-control
site_description: A reference framework for thruster-assisted legged robots, in Python on Pinocchio
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

hooks:
  - tools/mkdocs_hooks.py  # the parameter tables, generated from the dataclasses

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            docstring_options:
              # "q, v: ..." documents two parameters in one entry, as several modules do
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_submodules: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_if_no_docstring: false
            heading_level: 2

nav:
  - Home: index.md
  - Tutorials:
      - tutorials/index.md
      - Write and register a controller: tutorials/controller.md
      - Edit the URDF and rerun the paper: tutorials/urdf.md
      - Run a sweep and read its table: tutorials/sweep.md
  - User guide:
      - Controllers: controllers.md
      - Scenarios: scenarios.md
      - Scenario schema: scenario-schema.md
      - Robots and overlays: robots.md
      - Sweeps: sweeps.md
      - Replays and figures: figures.md
  - The science:
      - The paper's run: paper.md
      - The ERG: erg.md
      - Jumps: jumps.md
      - Thrusters: thrusters.md
      - Contact: contact.md
  - Development:
      - Architecture: architecture.md
      - Benchmarks: benchmarks.md
      - Mutation score: mutation.md
  - API reference:
      - reference/index.md
      - harpy_control: reference/harpy_control.md
      - sim: reference/sim.md
      - viz: reference/viz.md
