"""Scenario YAML: the bundled setups carry the paper's numbers; bad files fail
with a message naming the key and the file."""
import math

import pytest
import yaml

from gnuradio.gyrocopter.core.paths import DEFAULT_SCENARIO
from gnuradio.gyrocopter.core.scenario import (ScenarioError, default_scenario, load_scenario,
                                              scenario_from_dict)


def test_default_is_the_paper_simulation():
    sc = default_scenario()
    assert sc.source == DEFAULT_SCENARIO
    assert len(sc.tags) == 5
    a = sc.area
    assert (a.xmax - a.xmin, a.ymax - a.ymin) == (1000.0, 1000.0)
    assert sc.rssi_noise_db == 2.0
    for t in sc.tags:
        assert (t.power_dbm, t.pathloss_n, t.sigma_q_m, t.period_s) == (20.0, 3.0, 2.0, 1.0)
        assert t.pulse_width_s == pytest.approx(0.018)
    assert sc.vehicle.speed_m_s == 10.0 and sc.vehicle.yaw_rate_deg_s == 40.0
    assert (sc.estimator.power_dbm, sc.estimator.pathloss_n) == (10.0, 2.0)
    assert sc.estimator.localized_det == 2e4
    assert sc.terrain.type == "synthetic" and sc.terrain.relief_m > 0


def test_field_trial_setup():
    sc = load_scenario("field_trial")
    assert len(sc.tags) == 4
    assert all(t.sigma_q_m == 0.0 for t in sc.tags)          # stationary
    assert sc.area.hectares == pytest.approx(40.86, abs=0.01)
    assert sc.vehicle.speed_m_s == 5.5 and sc.vehicle.yaw_rate_deg_s == 40.0
    assert sc.rssi_noise_db == 5.0
    assert sc.terrain.type == "jacksboro"


def _write(tmp_path, data, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _base():
    with open(DEFAULT_SCENARIO) as f:
        return yaml.safe_load(f)


@pytest.mark.parametrize("mutate, key, words", [
    (lambda d: d.update(colour="red"), "colour", "unknown key"),
    (lambda d: d["receiver"].update(gain_dbx=3), "receiver.gain_dbx", "unknown key"),
    (lambda d: d["tags"][2].update(freq_hz="lots"), "tags[2].freq_hz", "number"),
    (lambda d: d["tags"][1].update(pathloss_n=-1), "tags[1].pathloss_n", "> 0"),
    (lambda d: d["tags"][0].update(freq_hz=160e6), "tags[0].freq_hz", "receiver band"),
    (lambda d: d["tags"][4].update(x=5000.0), "tags[4].x", "outside the area"),
    (lambda d: d.update(seed=1.5), "seed", "integer"),
    (lambda d: d["vehicle"]["path"].update(waypoints=[[1, 2], [3]]), "vehicle.path.waypoints[1]",
     "[x, y]"),
    (lambda d: d["receiver"].update(sample_format="cu8"), "receiver.sample_format", "one of"),
    (lambda d: d["area"].update(xmax=-5.0), "area.xmax", "> area.xmin"),
    (lambda d: d.pop("origin"), "origin", "required"),
    (lambda d: d.update(tags=[]), "tags", "non-empty"),
    (lambda d: d["terrain"].update(type="lunar"), "terrain.type", "one of"),
    (lambda d: d["tag_defaults"].update(powr=1.0), "tag_defaults.powr", "unknown key"),
    (lambda d: d.update(terrain=5), "terrain", "mapping"),
    (lambda d: d.update(start_time="yesterday"), "start_time", "ISO 8601"),
])
def test_errors_name_key_and_file(tmp_path, mutate, key, words):
    data = _base()
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    text = str(err.value)
    assert path in text
    assert f"'{key}'" in text
    assert words in text


def test_yaml_syntax_error_names_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("area: {xmin: 0, xmax: [\n")
    with pytest.raises(ScenarioError, match="broken.yaml"):
        load_scenario(str(path))


def test_missing_file():
    with pytest.raises(FileNotFoundError, match="no_such_scenario"):
        load_scenario("no_such_scenario.yaml")


def test_tag_defaults_and_string_numbers():
    data = _base()
    data["tag_defaults"]["power_dbm"] = 7.0
    data["tags"][0]["freq_hz"] = "150.02e6"      # PyYAML reads this as text
    data["tags"][1]["power_dbm"] = 3.0
    sc = scenario_from_dict(data, "inline")
    assert sc.tags[0].freq_hz == 150.02e6
    assert sc.tags[0].power_dbm == 7.0 and sc.tags[1].power_dbm == 3.0


def test_sensitivity_from_detection_snr():
    sc = default_scenario()
    rx = sc.receiver
    # E/N0 = P - N + 10 log10(w fs) equals detection_snr_db at the sensitivity
    s = rx.sensitivity_for(0.018)
    assert s - rx.noise_dbm() + 10 * math.log10(0.018 * rx.samp_rate) == pytest.approx(
        rx.detection_snr_db)
