"""Learning domain: the contact-field network, its losses, data assembly, metrics and training loop.

Pure arrays in, arrays out: nothing here reads zarr, params.yaml or the CLI (docs/design.md 7).
"""
