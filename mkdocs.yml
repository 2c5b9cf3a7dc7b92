site_name: crashval
site_description: Verification and validation of lumped-mass vehicle crash models
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy]
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          # The package in its installed layout (docs/hooks.py makes it): in the repository,
          # crashval/ is only the top package.
          paths: [build/api-src]
          options:
            show_source: false
            show_root_heading: true
            docstring_style: null
            show_signature_annotations: true
            separate_signature: true
exclude_docs: |
  hooks.py
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
nav:
  - Home: index.md
  - Tutorials:
      - Your first run: tutorials/first-run.md
      - Teaching: tutorials/teaching.md
      - "Notebook: the seed three ways": tutorials/the_seed_three_ways.md
      - "Notebook: the step and the method": tutorials/step_and_method.md
      - "Notebook: a parameter study": tutorials/a_parameter_study.md
  - How-to guides:
      - A CI regression job: how-to/ci-regression.md
      - Adding an engine: how-to/add-engine.md
      - An external program: how-to/external-program.md
      - Validating against a crash test: how-to/validate.md
      - Calibrating to targets: how-to/calibrate.md
      - Sweeps, on a Dask cluster too: how-to/sweeps.md
  - Explanation:
      - Numerical methods: explanation/methods.md
      - Contact laws: explanation/contact-laws.md
      - "Verdicts: what each state tests": explanation/tolerances.md
      - What the seed comparison shows: explanation/seed-comparison.md
      - Files from others: explanation/files-from-others.md
  - Reference:
      - Python API: reference/api.md
      - Using the API: reference/api-guide.md
      - Command line: reference/cli.md
      - The commands: reference/commands.md
      - Scenario file: reference/scenario.md
      - Writing scenario files: reference/scenario-files.md
      - Metrics: reference/metrics.md
      - Metrics, explained: reference/metrics-guide.md
      - Layout: reference/layout.md
