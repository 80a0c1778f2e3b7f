"""The small plan the report, table, CLI and API tests share (a helper, not a test)."""

from __future__ import annotations

from pathlib import Path

from paper_configs import paper_case_config


def small_config(tmp_path: Path, **changes) -> Path:
    """The paper's move as a smooth fixed-time plan (100 ms) on a 3 × 12 mesh: ~1 s."""
    tables = {"objective": {"kind": "torque_rate", "duration": 0.1},
              "mesh": {"intervals": 3, "degree": 12, "refine": False}}
    for table, values in changes.items():
        tables.setdefault(table, {}).update(values)
    return paper_case_config(tmp_path, **tables)
