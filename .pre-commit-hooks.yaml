# pre-commit hooks of qft (https://pre-commit.com): gate a repository's QFT specs on every commit.
#   repos:
#     - repo: <this repository's URL>
#       rev: <a tag or commit>
#       hooks:
#         - id: qft-check
- id: qft-check
  name: qft check (QFT specs)
  description: Check every changed QFT design spec; a failing design (exit 1) or a bad spec (exit 2) stops the commit.
  entry: qft-check-specs
  language: python
  files: \.ya?ml$
  require_serial: true
