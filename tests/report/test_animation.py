"""The GIF of a plan (flexmotion.report.animation): what it shows, checked on its pixels.

Reference: the plan itself. The platform (drawn red) must start and end where the move does
(the move is +30 mm in x: its centroid moves right, not up or down), the title must be on
every frame, and the frames must change while the robot moves and hold at the end.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from flexmotion.planning import MeshOptions, Move, Planner
from flexmotion.report.animation import FRAMES, animate_plan
from flexmotion.robots import reference_parameters

Y0 = 0.1875 / math.sqrt(3)
MOVE = Move(start=(0.1875, Y0, 0.0), goal=(0.2175, Y0, 0.0))


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    params, limits = reference_parameters()
    plan = Planner(params, limits, mesh=MeshOptions(intervals=4, degree=6, refine=False)).plan(
        MOVE, verify=False)
    path = animate_plan(plan, tmp_path_factory.mktemp("gif") / "move.gif", fps=20)
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.info["loop"] == 0
        images = []
        for k in range(gif.n_frames):
            gif.seek(k)
            images.append(np.asarray(gif.convert("RGB"), dtype=int))
    return images


def _platform_centroid(image):
    red = (image[..., 0] > 150) & (image[..., 1] < 90) & (image[..., 2] < 90)
    rows, cols = np.nonzero(red)
    assert rows.size > 50  # the platform is drawn
    return cols.mean(), rows.mean()


def test_the_platform_moves_right_as_planned(frames):
    (x0, y0), (x1, y1) = _platform_centroid(frames[0]), _platform_centroid(frames[-1])
    assert x1 - x0 > 10  # pixels; the 30 mm move spans ~35 of them at this scale
    assert abs(y1 - y0) < 0.2 * (x1 - x0)


def test_every_frame_has_its_title_and_the_frames_change(frames):
    # Identical hold frames are merged by the GIF encoder; the moving ones are all there.
    assert len(frames) >= FRAMES - 2
    for image in frames:
        assert np.count_nonzero(image[:35].min(axis=2) < 100) > 100  # title text, top band
    changed = sum(np.any(a != b) for a, b in zip(frames, frames[1:], strict=False))
    assert changed >= len(frames) - 3
