"""Campaign files: validation errors name the file, the line and the key; exit code 2."""

import subprocess
import sys

import pytest

from taguchi_tune.campaign.config import load_campaign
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
