"""The tools.zarr codec: tools rebuilt from an artifact and written again give the same arrays and attrs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.store import ArtifactWriter, open_artifact
from schemas.tools import TOOLS
from stages.tools_codec import tool_geometry, write_tools


def test_write_then_read_is_the_identity(tiny_tools: Path, tmp_path: Path) -> None:
    art = open_artifact(tiny_tools, TOOLS)
    tools = [tool_geometry(art, i) for i in range(len(art.numpy("category")))]
    w = ArtifactWriter(tmp_path / "again.zarr", TOOLS)
    write_tools(w, tools)
    w.finalize({"stage": "test"})
    again = open_artifact(tmp_path / "again.zarr", TOOLS)
    for name in TOOLS.arrays:
        np.testing.assert_array_equal(again.numpy(name), art.numpy(name), err_msg=name)
    assert {k: v for k, v in again.attrs.items() if k != "scf"} == {k: v for k, v in art.attrs.items() if k != "scf"}
