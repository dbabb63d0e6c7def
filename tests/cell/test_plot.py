"""The clearance picture is written (atomically) in the requested format."""

from __future__ import annotations

import numpy as np

from humrep_lab.cell.cell import Box, Cell, Pedestal
from humrep_lab.cell.clearance import build_scene
from humrep_lab.cell.plot import plot_frame
from humrep_lab.cell.specimen import Specimen
from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes


def test_plot_frame_writes_png_and_svg(tmp_path):
    cell = Cell(floor_z=-0.4, pedestal=Pedestal(), keep_out=(Box("t", (1, 0, 0), (0.5, 0.5, 0.5)),))
    scene = build_scene(cell, Specimen.for_activity("JJ", 0.3),
                        virtual_toolframes(Fixture()).T_EE_H[3])
    png = plot_frame(scene, np.radians([10, 20, -10, 30, -60, 45]), tmp_path / "a.png", "t")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = plot_frame(scene, np.zeros(6), tmp_path / "a.svg")
    assert b"<svg" in svg.read_bytes()[:400]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "a.svg"]
