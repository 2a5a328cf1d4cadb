# The quick checks before each commit (`make check` runs them all, the model's generated code included):
#   .venv/bin/pre-commit install     # once, after `make setup`
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check
        language: system
        types: [python]
      - id: protocol-generated
        name: protocol headers and doc tables fresh
        entry: .venv/bin/python -m host.protocol_gen --check
        language: system
        files: ^(firmware/protocol/|host/protocol|firmware/lib/proto/proto_defs|docs/(logger-)?protocol\.md)
        pass_filenames: false
      - id: rig-set-table
        name: docs/trial.md --rig-set table fresh
        entry: .venv/bin/python -m hil_sim.rig.rig_set_doc --check
        language: system
        files: ^(hil_sim/|docs/trial\.md)
        pass_filenames: false
      - id: fuzz-seeds
        name: fuzz seed corpora fresh
        entry: .venv/bin/python tools/fuzz_seeds.py --check
        language: system
        files: ^(firmware/protocol/|firmware/fuzz/|tools/fuzz_seeds\.py)
        pass_filenames: false
