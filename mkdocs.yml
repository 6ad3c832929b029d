# The API reference and the design notes, built by `make docs` into build/docs
# (`mkdocs build --strict`: a warning, a broken link or a docstring that does not render,
# fails the build).
site_name: owmm-logs
site_description: Record, replay, inspect and synthesise OWMM agent episodes as ROS 2 MCAP logs
docs_dir: docs
site_dir: build/docs
theme:
  name: mkdocs
  navigation_depth: 3

nav:
  - Home: index.md
  - Use the library: library.md
  - Design: design.md
  - API reference:
      - Reading logs: api/reader.md
      - Writing logs: api/writer.md
      - The episode model: api/episode.md
      - The contract: api/contract.md
      - Errors: api/errors.md
      - Replay: api/replay.md
      - Record: api/record.md

markdown_extensions:
  - toc:
      permalink: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            # The docstrings are prose with `code` in backticks and no Args/Returns
            # sections: rendered as Markdown as written, not parsed as Google or NumPy style.
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            # Dataclass fields and plain properties (EpisodeInfo.task, Step.model) carry no
            # docstring of their own but are half of the API.
            show_if_no_docstring: true
            heading_level: 2
