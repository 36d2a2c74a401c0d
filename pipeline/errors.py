"""Errors a user can fix. The CLI prints their message alone and exits with code 2."""

from __future__ import annotations


class UserError(Exception):
    """Bad input (params, artifacts, recordings, arguments): one clear message, exit code 2."""

    exit_code = 2


class ParamsError(UserError):
    pass


class SchemaError(UserError):
    pass


class AlignmentError(UserError):
    """Dask blocks that would write into the same shard from several tasks (silent data loss, zarr #3514)."""


def warn(message: str) -> None:
    """A warning a user should see (a recording accepted without a manifest, episodes skipped): one line on stderr."""
    import sys

    print(f"warning: {message}", file=sys.stderr, flush=True)
