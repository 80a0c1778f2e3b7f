"""The paper's case as a TOML plan file with some tables changed (a helper, not a test)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import tomli_w

EXAMPLE = Path(__file__).parents[1] / "examples" / "paper_case.toml"


def paper_case_config(tmp_path: Path, **changes) -> Path:
    """Write ``examples/paper_case.toml`` with ``changes`` (table → keys) merged in; its path.

    Every plan file the tests write starts here, so a change to the shipped example reaches
    all of them. The GIF is off unless a test asks for it.
    """
    data = tomllib.loads(EXAMPLE.read_text())
    data["output"].update(animation=False)
    for table, values in changes.items():
        data.setdefault(table, {}).update(values)
    path = tmp_path / "case.toml"
    path.write_text(tomli_w.dumps(data))
    return path
