# The API reference site: `pip install ".[docs]" && mkdocs build --strict` writes site/.
# The narrative is docs/*.md; the reference (docs/api/) is generated from the docstrings by
# mkdocstrings, one page per layer, each rendering a whole package with its submodules, so
# a new module appears without touching this file and a new subpackage needs one page and
# one nav line. tests/test_docs_site.py checks that every name of every __all__ is in it.
site_name: softmpc
site_description: Model-based control of multi-segment soft bending actuators (PCC), Pinocchio-backed
docs_dir: docs
strict: true
# An artefact opened from the disk (no server): page links end in .html, and no page loads
# anything from the network (system fonts). Search needs a server: `mkdocs serve`.
use_directory_urls: false
# Links to a missing #anchor or an unrecognised target fail the strict build too.
validation:
  anchors: warn
  unrecognized_links: warn
theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      toggle: {icon: material/weather-night, name: Dark theme}
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      toggle: {icon: material/weather-sunny, name: Light theme}
hooks:
  - scripts/tools/mkdocs/hooks.py
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      # A re-exported name links to its definition instead of repeating it.
      custom_templates: scripts/tools/mkdocs/templates
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            extensions:
              # :class:`X` and the other Sphinx roles of the docstrings as links
              - scripts/tools/mkdocs/griffe_sphinx_roles.py:SphinxRoles
            show_submodules: true
            show_root_heading: true
            show_root_full_path: true
            show_if_no_docstring: true
            # private names, and the dunders that are machinery rather than API
            filters: ["!^_[^_]", "!^__(all|getattr|dir|repr)__$"]
            members_order: source
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            merge_init_into_class: true
            heading_level: 2
nav:
  - Home: index.md
  - Guide:
      - Architecture: architecture.md
      - Contributing: contributing.md
      - The model: model.md
      - Actuation: actuation.md
      - Hybrid robots: hybrid.md
      - Contact: contact.md
      - The paper's errata: paper-notes.md
      - Control: control.md
      - Derivatives: derivatives.md
      - Viewer: viewer.md
      - Video: video.md
      - Gymnasium environments: environments.md
      - Batched simulation and the vector env: batch.md
      - Command line: cli.md
      - Errors: errors.md
      - Sweeps: sweeps.md
      - Identification: identification.md
      - Estimation and adaptation: estimation.md
      - Viscoelastic segments: viscoelasticity.md
      - Hardware (real-time loop): hardware.md
      - MCAP, ROS 2 bags, Foxglove: logging.md
      - Performance: performance.md
  - API reference:
      - api/index.md
      - errors: api/errors.md
      - model: api/model.md
      - controllers: api/controllers.md
      - references: api/references.md
      - sim: api/sim.md
      - realtime: api/realtime.md
      - analysis: api/analysis.md
      - io: api/io.md
      - ident: api/ident.md
      - estimators: api/estimators.md
      - viz: api/viz.md
      - studies: api/studies.md
      - envs: api/envs.md
      - bench: api/bench.md
      - cli: api/cli.md
