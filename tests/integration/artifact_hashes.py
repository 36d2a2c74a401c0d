"""The sha256 of every file under an artifacts directory, as a TSV, and the comparison of two such records.

A restructuring keeps every output byte: record the artifacts of a config before it, run the same config after it,
and compare (docs/decisions.md #49):

    python -m tests.integration.artifact_hashes record artifacts > before.tsv
    python -m tests.integration.artifact_hashes compare before.tsv artifacts

`compare` prints each file that differs, is missing or is new, and exits 1 if any does.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

#: the engine's own bookkeeping under artifacts/, not outputs (locks, staging of runs in flight)
SKIPPED_PARTS = (".locks", ".staging")


def file_hashes(root: Path) -> dict[str, str]:
    """{path relative to root's parent: sha256} of every output file under root, sorted by path."""
    out = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root.parent)
        if path.is_file() and not any(part in SKIPPED_PARTS for part in rel.parts):
            out[rel.as_posix()] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def read_record(path: Path) -> dict[str, str]:
    rows = (line.split("\t") for line in path.read_text().splitlines() if line and not line.startswith("#"))
    return {name: digest for digest, name in rows}


def differences(before: dict[str, str], after: dict[str, str]) -> list[str]:
    """One line per file whose bytes changed, that went missing or that is new."""
    lines = [f"changed {k}" for k in sorted(before.keys() & after.keys()) if before[k] != after[k]]
    lines += [f"missing {k}" for k in sorted(before.keys() - after.keys())]
    lines += [f"new {k}" for k in sorted(after.keys() - before.keys())]
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="print the TSV of an artifacts directory")
    rec.add_argument("root", type=Path)
    rec.add_argument("--comment", default="", help="a first line saying what the record is of")
    cmp = sub.add_parser("compare", help="compare a record with an artifacts directory")
    cmp.add_argument("record", type=Path)
    cmp.add_argument("root", type=Path)
    args = ap.parse_args(argv)
    if args.command == "record":
        if args.comment:
            print(f"# {args.comment}")
        for name, digest in file_hashes(args.root).items():
            print(f"{digest}\t{name}")
        return 0
    before, after = read_record(args.record), file_hashes(args.root)
    diff = differences(before, after)
    print("\n".join(diff) if diff else f"identical: {len(after)} of {len(before)} files")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
