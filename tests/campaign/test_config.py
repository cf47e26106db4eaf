"""Campaign files: validation errors name the file, the line and the key; exit code 2."""

import re
import subprocess
import sys

import pytest
from pydantic import ValidationError

from taguchi_tune.campaign.config import CampaignConfig, load_campaign
from taguchi_tune.errors import InputError

CLI = [sys.executable, "-m", "taguchi_tune"]


def line_of(text, needle):
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_the_packaged_campaign_is_valid(tmp_path, campaign_text):
    path = tmp_path / "c.toml"
    path.write_text(campaign_text())
    config, _ = load_campaign(str(path))
    assert config.axis_names == [f"M{i}" for i in range(1, 9)]
    assert config.groups["II"].windows["KP"] == [40, 70, 100]  # the paper's Table 2
    assert config.groups["II"].initial == {"KP": 80, "KI": 4, "KL": 800, "KF": 100}  # Table 1


@pytest.mark.parametrize(
    ("old", "new", "needle", "message"),
    [
        ("max_stages = 4", "max_stages = 4\nmax_stagez = 5", "max_stagez",
         "key 'doe1.max_stagez': unknown key"),
        ("max_stages = 4", 'max_stages = "four"', "max_stages", "key 'doe1.max_stages'"),
        ("KP = [40, 70, 100]", "KP = [40, 70, 3000]", "KP = [40, 70, 3000]",
         "outside the bounds [1, 2000]"),
        ("KP = [40, 70, 100]", "KP = [70, 40, 100]", "KP = [70, 40, 100]", "ascending"),
        ('representative = "M5"', 'representative = "M9"', 'representative = "M9"',
         "key 'groups.II.representative'"),
        ('kind = "simulator"', 'kind = "robot"', 'kind = "robot"', "key 'backend.kind'"),
        ("initial = { KP = 80,", "initial = { KP = 5000,", "KP = 5000",
         "initial KP = 5000 lies outside its bounds [1, 2000]"),
        ("bounds = [1, 2000]", "bounds = [1, nan]", "bounds = [1, nan]", "not a finite number"),
        ('axes = ["M4", "M5", "M6"]', 'axes = ["M4", "", "M6"]', 'axes = ["M4", "", "M6"]',
         "axis name '' must start with a letter"),
        ("[factors.KL]", "[factors.\"K L\"]", "K L", "factor name 'K L' must start"),
        ("seed = 2000", 'seed = 2000\nretries = -1', "retries = -1", "key 'retries'"),
        ("[doe1]", "[safety]\nfollowing_error_limit = -5\n\n[doe1]",
         "following_error_limit = -5", "key 'safety.following_error_limit'"),
        ("unit_variation = true", "unit_variation = true\ntimeout_s = 1e308", "timeout_s",
         "key 'backend.timeout_s': 1e+308 is too large"),
        ("unit_variation = true", "unit_variation = true\nworkers = 2", "workers",
         "key 'backend.workers': unknown key"),
        ("noise = { feedrate = [1350, 4000, 6800] }", "noise = { feedrate = [] }",
         "noise = { feedrate = [] }", "needs at least one level"),
    ],
)
def test_bad_campaign_files(tmp_path, campaign_text, old, new, needle, message):
    text = campaign_text(**{old: new})
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        load_campaign(str(path))
    assert message in str(err.value)
    assert f"line {line_of(text, needle)}" in str(err.value)
    proc = subprocess.run([*CLI, "run", str(path), "--store", str(tmp_path / "s.sqlite")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "s.sqlite").exists()  # nothing written for a bad file


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('motor = "CSMG-04"', 'motor = "CSMG-99"', "unknown motor 'CSMG-99'"),
        ('motor = "CSMG-04"', 'motor = "CSMG-02"', "axis M5 of the Eclipse is a CSMG-04, not a "
                                                   "CSMG-02"),
        ("noise = { feedrate = [1350, 4000, 6800] }", "noise = { feedrate = [0, 4000, 6800] }",
         "noise feedrate must be positive, got 0"),
        ("noise = { feedrate = [1350, 4000, 6800] }", "noise = { speed = [1350, 4000, 6800] }",
         "need the noise factor 'feedrate'"),
        ('axes = ["M7", "M8"]', 'axes = ["M7"]', "machine runs of the simulated Eclipse move all"),
        ("[factors.KF]", "[factors.FF2]\nbounds = [0, 10]\n[factors.KF]",
         "does not know factor(s) FF2"),
    ],
)
def test_campaigns_the_simulator_cannot_run_are_refused_before_anything_is_written(
        tmp_path, campaign_text, old, new, message):
    text = campaign_text(**{old: new})
    if "FF2" in new:  # a factor needs its windows and initial values in every group
        text = text.replace("KF = 100 }", "KF = 100, FF2 = 0 }").replace(
            "KF = 3 }", "KF = 3, FF2 = 0 }").replace(
            "KF = [100, 200, 300] }", "KF = [100, 200, 300], FF2 = [0, 1, 2] }").replace(
            "KF = [0, 100, 200] }", "KF = [0, 100, 200], FF2 = [0, 1, 2] }")
    path = tmp_path / "c.toml"
    path.write_text(text)
    proc = subprocess.run([*CLI, "run", str(path), "--store", str(tmp_path / "s.sqlite")],
                          capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


@pytest.mark.parametrize(("kwargs", "says"), [
    ({"seed": "7"}, "seed: text where a number is expected"),
    ({"retries": 2.0}, "retries: a decimal number where a whole number is expected"),
    ({"factors": {"KP": {"integer": "yes"}}}, "integer: text where true or false is expected"),
    ({"factors": {"KP": {"bounds": [0, "5"]}}}, "bounds.1: text where a number is expected"),
    ({"doe2": {"step_factor": True}}, "step_factor: a boolean where a number is expected"),
])
def test_a_campaign_built_in_python_is_as_strict_as_the_file(kwargs: dict[str, object],
                                                              says: str) -> None:
    # The same coercions the file refuses with their line (test_bad_inputs) are refused when
    # the models are built directly: "7" is not the seed 7 from Python either.
    base: dict[str, object] = {"factors": {"KP": {"bounds": [0, 10]}}, "axes": {"X": {}}}
    with pytest.raises(ValidationError, match=re.escape(says)):
        CampaignConfig(**(base | kwargs))  # type: ignore[arg-type]
    assert CampaignConfig(**base).factors["KP"].bounds == (0.0, 10.0)  # type: ignore[arg-type]
