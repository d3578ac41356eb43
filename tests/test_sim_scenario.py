"""Scenario files: the shipped ones load; malformed keys give one-line errors naming the key."""

import copy

import numpy as np
import pytest
import yaml

from vsplan.errors import VsplanError
from vsplan.examples import K_HAT_PAPER
from vsplan.sim.scenario import load_scenario, resolve, scenario_from_dict, shipped_scenarios

EXPECTED = {"fig2", "fig2_free", "fig2_ibvs", "fig2_straight_line", "rotation_09pi",
            "rotation_09pi_ibvs", "rotation_09pi_arm"}


def _fig2() -> dict:
    return yaml.safe_load(open(shipped_scenarios()["fig2"]))


def test_shipped_scenarios_load_and_resolve():
    assert EXPECTED <= set(shipped_scenarios())
    for name in EXPECTED:
        resolved = resolve(load_scenario(name))
        assert resolved.points_W.shape[1] == 3 and len(resolved.points_W) >= 4
        assert resolved.spec.name == name
    fig2 = resolve(load_scenario("fig2"))
    np.testing.assert_array_equal(fig2.K_hat, K_HAT_PAPER)
    assert fig2.spec.camera.noise_px == 1.0 and fig2.spec.robot.mode == "arm"
    assert len(fig2.points_W) == 9 and len(fig2.obstacles_W) == 1


def test_rotation_scenario_is_a_pure_rotation_about_the_optical_axis():
    r = resolve(load_scenario("rotation_09pi"))
    X = r.X_WC_desired.inverse().multiply(r.X_WC_initial)
    assert np.linalg.norm(X.translation()) < 1e-12
    angle_axis = X.rotation().ToAngleAxis()
    assert abs(angle_axis.angle() - 0.9 * np.pi) < 1e-3
    assert abs(abs(angle_axis.axis()[2]) - 1.0) < 1e-9
    assert np.ptp(r.points_W[:, 2]) == 0.0     # planar target


@pytest.mark.parametrize("edit, key", [
    (lambda d: d.update(color="red"), "color"),
    (lambda d: d["camera"].update(K_hatt=[[1]]), "camera.K_hatt"),
    (lambda d: d["camera"].update(K_hat=[[1, 2], [3, 4]]), "camera.K_hat"),
    (lambda d: d["robot"].update(mode="teleport"), "robot.mode"),
    (lambda d: d["controller"].update(gain="fast"), "controller.gain"),
    (lambda d: d["cameras"]["initial"].update(position=[0, 0]), "cameras"),
    (lambda d: d.update(obstacles=[{"center": [0, 0, 0], "radius": -1}]), "obstacles[0].radius"),
    (lambda d: d["target"].update(scale_points=[0, 99]), "target.scale_points"),
    (lambda d: d.update(format=2), "format"),
    (lambda d: d.update(duration_s=-1.0), "duration_s"),
])
def test_malformed_scenarios_are_one_line_errors_naming_the_key(edit, key):
    data = copy.deepcopy(_fig2())
    edit(data)
    with pytest.raises(VsplanError) as info:
        scenario_from_dict(data)
    message = str(info.value)
    assert "\n" not in message
    assert key in message


def test_unreadable_and_invalid_yaml_files(tmp_path):
    with pytest.raises(VsplanError, match="cannot read"):
        load_scenario(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: 1\ncamera: [unclosed\n")
    with pytest.raises(VsplanError, match="not valid YAML"):
        load_scenario(bad)


def test_shipped_descriptions_name_their_robot():
    from vsplan.sim.scenario import load_scenario, shipped_scenarios

    for name in shipped_scenarios():
        s = load_scenario(name)
        text = s.description.lower()
        if s.robot.mode == "free":
            assert "free" in text and "rendered" not in text, name
        else:
            assert "arm" in text and "rendered" in text, name
