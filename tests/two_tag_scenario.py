"""A two-tag scenario file for the tests that fly whole IQ-level missions through
the CLI (test_kill_resume, test_survey_iq): paper_sim's tags 2 and 3 only, so a
mission takes a minute or two instead of five."""
import yaml

from gnuradio.gyrocopter.core.scenario import default_scenario


def write_two_tag_scenario(directory):
    """Write ``two_tags.yaml`` into ``directory``; returns its path (str)."""
    sc = default_scenario()
    sc = sc.replace(tags=sc.tags[2:4], name="two_tags")
    path = directory / "two_tags.yaml"
    with open(path, "w") as f:
        yaml.safe_dump(sc.to_dict(), f, sort_keys=False)
    return str(path)
