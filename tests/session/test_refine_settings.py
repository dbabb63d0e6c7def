"""The session's ``[settings.refine]`` table becomes the refinement's settings, and a bad one is
refused naming the table (before any robot run)."""

from __future__ import annotations

import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.program.refine import RefineSettings
from humrep_lab.session.lab_steps import refine_settings


def test_the_table_sets_the_refinement_and_keeps_the_other_defaults():
    s = refine_settings({"iterations": 3, "virtual_iterations": 6,
                         "operator_filter": "planner", "virtual_load_weight": 0})
    assert (s.iterations, s.virtual_iterations, s.operator_filter, s.virtual_load_weight) \
        == (3, 6, "planner", 0)
    default = refine_settings({})
    assert default.iterations == 2                      # the session's own default
    assert default.operator_filter == RefineSettings().operator_filter
    assert default.virtual_iterations == RefineSettings().virtual_iterations
    assert default.virtual_load_weight == RefineSettings().virtual_load_weight


@pytest.mark.parametrize("table, words", [
    ({"iteration": 3}, "unknown key"),
    ({"operator_filter": "plant"}, "operator_filter"),
    ({"iterations": -1}, "iterations"),
    ({"virtual_iterations": 2.5}, "whole numbers"),
    ({"iterations": True}, "whole numbers"),
    ({"virtual_load_weight": "3"}, "virtual_load_weight"),
    ({"virtual_load_weight": -1.0}, "virtual_load_weight"),
])
def test_a_bad_table_is_refused_naming_it(table, words):
    with pytest.raises(InputFormatError, match=words) as info:
        refine_settings(table)
    assert "settings.refine" in str(info.value)
