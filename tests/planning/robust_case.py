"""The paper's move planned on the fixed 6 × 10 mesh: where the robust-planning tests start."""

from __future__ import annotations

import dataclasses
import pathlib

import flexmotion
from flexmotion.planning import load_config
from flexmotion.planning.config import MeshOptions
from flexmotion.planning.run import setup_from_config

EXAMPLE = pathlib.Path(flexmotion.__file__).parents[2] / "examples" / "paper_case.toml"


def nominal_paper_case():
    """(config, planner, nominal plan) of the paper's move on the fixed 6 × 10 mesh."""
    config = dataclasses.replace(load_config(EXAMPLE), mesh=MeshOptions(
        intervals=6, degree=10, refine=False))
    planner = setup_from_config(config)
    return config, planner, planner.plan(config.move)
