# The reference as a site: `make docs` (mkdocs build --strict into build/site/); tests/test_docs_site.py builds it in
# `make test`, so a broken link or anchor fails the tests. The repository's README.md is the front door; docs/README.md
# is the site's first page.
site_name: rig — HIL test rig for servo-pneumatic motion control
docs_dir: docs
site_dir: build/site
use_directory_urls: false  # the built pages open from the file system, no server needed
theme:
  name: material
  features: [navigation.sections, navigation.top, search.highlight, content.code.copy]
plugins:
  - search
markdown_extensions:
  - tables
  - admonition
  - attr_list
  - md_in_html
  - toc:
      permalink: true
      # GitHub's anchors (lowercase, punctuation dropped, each space a hyphen): the links in these pages work on
      # GitHub and in the site alike
      slugify: !!python/object/apply:pymdownx.slugs.slugify {kwds: {case: lower}}
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.highlight
extra_javascript:
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: README.md
  - Using the rig:
      - Runs, exit status, suites and CI: commands.md
      - Profiles: profiles.md
      - Records: records.md
      - After a run: analysis.md
      - The live dashboard: dashboard.md
  - The CAN path and the bench:
      - The CAN path: can.md
      - DAQ backends: daq.md
      - A bench, step by step: bench.md
      - Host set-up: host.md
      - Calibrating the sim: calibrating.md
  - Batch work:
      - Campaigns and tuning: campaigns.md
      - Batching and GPU: batching-and-gpu.md
  - Extending:
      - Plugins: plugins.md
      - The rig from Python: api.md
      - How it is built: design.md
      - Architecture: architecture.md
  - The model:
      - Plant: plant.md
      - Controllers: controllers.md
      - Experiments: experiments.md
      - Readings: readings.md
      - Identification: identification.md
  - Results and speed:
      - Results: results.md
      - Speed: speed.md
