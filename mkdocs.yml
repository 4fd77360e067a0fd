site_name: lanesim
site_description: >-
  SUMO traffic simulation for training and judging automated lane-change and speed policies
repo_name: lanesim
docs_dir: docs
strict: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

# docs/hooks holds the build's own code (the reference hook, the docstring extension);
# it is not a page.
exclude_docs: |
  hooks/

hooks:
  - docs/hooks/reference.py

theme:
  name: material
  features:
    - navigation.tabs
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - search.suggest
    - search.highlight
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
      primary: indigo
      accent: amber

extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: false
  - pymdownx.inlinehilite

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
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            heading_level: 2
            extensions:
              - docs/hooks/griffe_rst.py:ReSTDocstrings

nav:
  - Home:
      - index.md
      - Getting started: getting-started.md
      - Changelog: changelog.md
  - Tutorial: tutorial.md
  - How-to:
      - Your own road: how-to/own-road.md
      - A real motorway from OpenStreetMap: how-to/osm-road.md
      - The traffic's fundamental diagram: how-to/traffic-diagram.md
      - Your own policy: how-to/own-policy.md
      - Stable-Baselines3 and CleanRL: how-to/sb3-cleanrl.md
      - Lane detection: how-to/lane-detection.md
      - Batches on a Ray cluster: how-to/ray-cluster.md
      - TensorBoard: how-to/tensorboard.md
      - Many egos in one SUMO: how-to/many-egos.md
  - Reference:
      - The environment: reference/env.md
      - Scenario keys: reference/scenario.md
      - Background drivers: reference/drivers.md
      - Batch specs and reports: reference/batch.md
      - KPIs: reference/kpis.md
      - Command line: reference/cli.md
      - API:
          - reference/api/index.md
          - core: reference/api/core.md
          - sim: reference/api/sim.md
          - observe: reference/api/observe.md
          - env: reference/api/env.md
          - agents: reference/api/agents.md
          - experiments: reference/api/experiments.md
  - Results:
      - results/index.md
      - Lane choice in highway3/dense: results/lane-choice.md
      - libsumo vs TraCI: results/libsumo-vs-traci.md
      - Environment speed: results/env-speed.md
      - Fidelity guard: results/fidelity.md
      - Training throughput: results/training-throughput.md
      - The learner thread: results/learner-thread.md
      - Memory over many episodes: results/memory.md
      - Batches, local and Ray: results/batches.md
      - Bundled DQN vs baselines: results/dqn-vs-baselines.md
      - Retraining dqn on the shipped settings: results/dqn-retrain.md
      - "The DQN's parts, one at a time": results/dqn-ablation.md
      - Driving without SUMO's guard (dqn_safe): results/dqn-safe.md
      - A network safe on its own (mask loss, teacher): results/dqn-safe-alone.md
      - The observation study: results/observation-study.md
      - Distributed training: results/distributed.md
      - Lane detection: results/lane-detection.md
      - Many egos: results/many-egos.md
      - Traffic flow (fundamental diagram): results/traffic.md
  - Reliability: reliability.md
