import json

import numpy as np
import pytest

from gym_uav_formation.sim.obstacles import (
    DENSITY_PRESETS,
    CylinderField,
    FieldConfig,
    generate_field,
    resolve_obstacles,
)


@pytest.mark.parametrize("preset,count", [("low", 50), ("medium", 75), ("high", 100)])
def test_presets_follow_the_paper(preset, count):
    field = resolve_obstacles(preset, np.random.default_rng(0))
    assert len(field) == count == DENSITY_PRESETS[preset]


def test_generated_field_respects_constraints():
    cfg = FieldConfig()
    for seed in range(5):
        f = generate_field(100, np.random.default_rng(seed), cfg)
        xmin, ymin, xmax, ymax = cfg.area
        assert np.all(f.xy[:, 0] - f.radius >= xmin) and np.all(f.xy[:, 0] + f.radius <= xmax)
        assert np.all(f.xy[:, 1] - f.radius >= ymin) and np.all(f.xy[:, 1] + f.radius <= ymax)
        assert np.all((f.radius >= cfg.radius_range[0]) & (f.radius <= cfg.radius_range[1] + 1e-12))
        assert np.all((f.height >= cfg.height_range[0]) & (f.height <= cfg.height_range[1] + 1e-12))
        # surfaces at least min_gap apart (brute force over pairs)
        for i in range(len(f)):
            for j in range(i):
                gap = np.hypot(*(f.xy[i] - f.xy[j])) - f.radius[i] - f.radius[j]
                assert gap >= cfg.min_gap - 1e-9
        # keep-out zone around the start is free
        d = np.hypot(*(f.xy - np.array(cfg.keepout_center)).T) - f.radius
        assert np.all(d >= cfg.keepout_radius - 1e-9)
        # sizes on the documented grid
        np.testing.assert_allclose(np.round((f.radius - 0.3) / 0.05), (f.radius - 0.3) / 0.05, atol=1e-9)


def test_seeded_rng():
    a = generate_field(75, np.random.default_rng(3))
    b = generate_field(75, np.random.default_rng(3))
    c = generate_field(75, np.random.default_rng(4))
    np.testing.assert_array_equal(a.data, b.data)
    assert not np.array_equal(a.data, c.data)


def test_continuous_sizes_when_steps_are_zero():
    f = generate_field(30, np.random.default_rng(0), FieldConfig(radius_step=0, height_step=0))
    assert len(np.unique(f.radius)) == 30


def test_impossible_configuration_is_named():
    with pytest.raises(ValueError, match="could place only"):
        generate_field(500, np.random.default_rng(0), FieldConfig(area=(0, 0, 10, 10)))
    with pytest.raises(ValueError, match="area"):
        FieldConfig(area=(0, 0, -1, 10)).validate()
    with pytest.raises(ValueError, match="radius_range"):
        generate_field(3, np.random.default_rng(0), FieldConfig(radius_range=(0.0, 1.0)))
    with pytest.raises(ValueError, match=">= 0"):
        generate_field(-1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown obstacle preset"):
        resolve_obstacles("dense", np.random.default_rng(0))


def test_list_and_json_inputs(tmp_path):
    rows = [(10.0, 2.0, 0.5, 5.0), (20.0, -3.0, 0.7, 4.0)]
    f = resolve_obstacles(rows, np.random.default_rng(0))
    np.testing.assert_array_equal(f.data, np.array(rows))
    path = tmp_path / "field.json"
    f.to_json(path)
    g = resolve_obstacles(str(path), np.random.default_rng(0))
    np.testing.assert_array_equal(g.data, f.data)
    path2 = tmp_path / "rows.json"
    path2.write_text(json.dumps([list(r) for r in rows]))
    np.testing.assert_array_equal(CylinderField.from_json(path2).data, f.data)
    with pytest.raises(ValueError, match="positive"):
        CylinderField.from_rows([(0, 0, -1, 2)])
    with pytest.raises(ValueError, match="finite"):
        CylinderField.from_rows([(0, np.nan, 1, 2)])
    with pytest.raises(ValueError, match=r"\(x, y, radius, height\)"):
        CylinderField.from_rows([(0, 1, 2)])


def test_horizontal_clearance_against_brute_force():
    f = generate_field(20, np.random.default_rng(1))
    pts = np.random.default_rng(2).uniform([0, -20, 0], [100, 20, 3], size=(200, 3))
    brute = np.array([min(np.hypot(*(q[:2] - c[:2])) - c[2] for c in f.data) for q in pts])
    np.testing.assert_allclose(f.horizontal_clearance(pts), brute)
    assert np.isinf(CylinderField().horizontal_clearance(pts)).all()
