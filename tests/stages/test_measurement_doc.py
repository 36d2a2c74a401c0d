"""The example in docs/measurement-format.md writes a recording that `measure` imports."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from pipeline.context import run_stage
from pipeline.store import open_artifact
from schemas.measurement import MEASURED
from tests.conftest import REPO, write_params


def test_doc_example_imports(workdir: Path) -> None:
    text = (REPO / "docs" / "measurement-format.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    exec(compile(code, "measurement-format.md", "exec"), {})
    write_params(workdir / "params.yaml", {"measure": {"source": "import", "path": "my_recording"}})
    for stage in ("measure", "calibrate", "label-real"):
        run_stage(stage)
    art = open_artifact(workdir / "artifacts/real/measured.zarr", MEASURED)
    assert art.numpy("markers").shape == (40, 2, 63, 3)
    assert np.array_equal(art.numpy("frame_offsets"), [0, 20, 40])
