"""The README's results table comes from evaluate's metrics by `scf report --table`, row for row."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from commands.cli import app
from report.readme import BEGIN, END, metrics_table, replace_block
from tests.conftest import REPO


def _metrics() -> dict[str, float | None]:
    m: dict[str, float | None] = {}
    for i, split in enumerate(("sim", "real_scraper", "real_crayon")):
        ref = "" if split == "sim" else "_oracle"
        for v in ("aligned", "no-prob"):
            m[f"{split}.{v}.f1{ref}"] = None if v == "no-prob" else 0.1 + i / 10
            m[f"{split}.{v}.f1_cal{ref}"] = None if v == "no-prob" else 0.456
            m[f"{split}.{v}.force_nmse{ref}"] = 0.995
            m[f"{split}.{v}.f1"] = 0.9  # the pseudo-GT score: not what the real columns report
    return m


def test_the_table_reads_sim_against_labels_and_real_against_the_oracle() -> None:
    rows = metrics_table(_metrics(), ("aligned", "no-prob")).splitlines()
    assert rows[0].startswith("| variant | sim F1 | sim f1_cal | sim nMSE | scraper F1")
    assert rows[2] == "| aligned | 0.90 | 0.46 | 0.99 | 0.20 | 0.46 | 0.99 | 0.30 | 0.46 | 0.99 |"
    assert rows[3] == "| no-prob | 0.90 | n/a | 0.99 | n/a | n/a | 0.99 | n/a | n/a | 0.99 |"


def test_replace_block_keeps_the_rest_and_refuses_a_file_without_markers() -> None:
    text = f"a\n{BEGIN}\nold\n{END}\nb\n"
    assert replace_block(text, "new") == f"a\n{BEGIN}\nnew\n{END}\nb\n"
    with pytest.raises(ValueError, match="expected the markers"):
        replace_block("no markers", "x")


def test_the_command_writes_the_readme_block(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "artifacts" / "eval").mkdir(parents=True)
    (tmp_path / "artifacts" / "eval" / "metrics.json").write_text(json.dumps(_metrics()))
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{BEGIN}\nstale\n{END}\n")
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["report", "--table", "--readme", str(readme)])
    assert res.exit_code == 0, res.output
    text = readme.read_text()
    assert "stale" not in text and "| aligned | 0.90 |" in text and "written by `scf report --table`" in text
    assert CliRunner().invoke(app, ["report", "--table", "--readme", str(REPO / "pyproject.toml")]).exit_code == 2


def test_the_readme_has_the_markers() -> None:
    text = (REPO / "README.md").read_text()
    assert text.index(BEGIN) < text.index(END)
