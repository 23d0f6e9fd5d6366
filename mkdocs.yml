# The documentation site: `make docs` builds it into build/site (offline: no fonts or
# scripts from elsewhere); `make test` builds it with --strict, so no link breaks.
site_name: Gesture teleoperation console
site_description: A browser console for driving a manipulator arm with a hand over a hand tracker
docs_dir: docs
site_dir: build/site
strict: true
use_directory_urls: false
theme:
  name: material
  font: false  # the system's fonts: nothing fetched from Google at run time
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
plugins:
  - search
  - offline
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Operator guide: operator-guide.md
  - Inputs: inputs.md
  - Tuning: tuning.md
  - Safety: safety.md
  - Security: security.md
  - The arm across the network: network.md
  - Driving the arms labs own: drivers.md
  - Reach Robotics arms: reach.md
  - The vehicle's camera: camera.md
  - Recording, replay and Foxglove: recording.md
  - Robots: robots.md
  - Architecture: architecture.md
  - Benchmarks: benchmarks.md
  - Testing: testing.md
  - Decisions: decisions/index.md
