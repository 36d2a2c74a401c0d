"""Typed contracts of the pipeline: params sections, artifact specs, the measurement format.

Imports nothing of the project, so every other package may depend on it.
"""
