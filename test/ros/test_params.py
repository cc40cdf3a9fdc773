"""The ROS side of the parameter table: descriptors, the README table."""

from pathlib import Path

import pytest

from tdectl_ros.core.config import node_params, param_table
from tdectl_ros.ros.params import readme_with_table, render_markdown_table

ROOT = Path(__file__).resolve().parents[2]


def test_readme_parameter_table_is_current():
    text = (ROOT / 'README.md').read_text()
    assert readme_with_table(text) == text, (
        'README.md parameter table is stale: run python -m tdectl_ros.ros.params --write '
        'README.md')


def test_rendered_table_has_one_row_per_parameter():
    rows = [r for r in render_markdown_table().splitlines() if r.startswith('| `')]
    assert [r.split('`')[1] for r in rows] == [s.name for s in param_table()]


def test_descriptors_follow_the_table():
    pytest.importorskip('rcl_interfaces')
    from tdectl_ros.ros.params import descriptor_for
    specs = {s.name: s for s in node_params('controller')}
    d = descriptor_for(specs['safety.joint_state_timeout'])
    assert d.read_only and d.floating_point_range[0].from_value == 1e-4
    assert d.floating_point_range[0].to_value == 10.0
    d = descriptor_for(specs['io.state_decimation'])
    assert not d.read_only and d.integer_range[0].from_value == 0
    d = descriptor_for(specs['options.compensation'])
    assert d.additional_constraints == 'one of: derived, paper, none'
    d = descriptor_for(specs['gains.mbar'])
    assert '> 0.0' in d.description and 'one value per joint' in d.description
