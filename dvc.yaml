# Generated from pipeline/registry.py by `scf dvc sync`; do not edit by hand.
stages:
  tools:
    cmd: scf run stage tools
    deps:
      - physics/__init__.py
      - physics/tools.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/params/tools.py
      - schemas/tools.py
      - stages/__init__.py
      - stages/tools.py
    params:
      - seed
      - tools
    outs:
      - artifacts/tools.zarr
