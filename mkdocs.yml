# The mjtestbed docs site: `make docs` builds it strict into site/ (a broken link fails).
site_name: mjtestbed
site_description: >-
  MuJoCo-backed physics testbed: physics-constrained, reproducible validation episodes for
  autonomous ground vehicles and logistics planners.
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  _hooks/
hooks:
  - docs/_hooks/mjtestbed_docs.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # Some docstrings document several parameters on one line ("a, b: ..."): accept it.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Guides:
      - Terrain and DEMs: terrain.md
      - Certify on your own terrain: certify-on-your-terrain.md
      - Physics and the vehicle: physics.md
      - Mobility consistency: mobility.md
      - Soil and moisture: soil.md
      - Logistics and events: logistics.md
      - Episodes and recording: episodes.md
      - Fleets and convoys: fleets.md
      - Resupply as physics: resupply.md
      - Live and web viewing: viewing.md
      - Digital twin and line of sight: twin.md
      - Experiments: experiments.md
      - Campaigns: campaigns.md
      - Testing your own SUT: testing-your-sut.md
      - SIL and Unreal: sil-and-unreal.md
      - The wire at scale: wire.md
      - DIS: dis.md
      - ROS 2: ros2.md
      - Batch physics: batch-physics.md
      - Reliability: reliability.md
  - Reference:
      - CLI: cli.md
      - ICD (bridge/): icd.md
      - Results: results.md
      - API:
          - Overview: api/index.md
          - terrain: api/terrain.md
          - physics: api/physics.md
          - logistics: api/logistics.md
          - fleet: api/fleet.md
          - kernel: api/kernel.md
          - wire (icd, transport): api/wire.md
          - sensing and twin: api/sensing-twin.md
          - recording and envs: api/recording.md
          - experiments and campaigns: api/experiments.md
          - SUTs: api/sut.md
          - ROS 2: api/ros2.md
  - Writing docs: contributing-docs.md
