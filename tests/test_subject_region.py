"""scripts/subject_region.py: the keypoint-free subject's region and the foreground it drops."""

from __future__ import annotations

import pytest
from helpers.recordings import CAMERAS
from script_modules import load_script

subject_region = load_script("subject_region")


@pytest.mark.slow
def test_the_region_covers_part_of_each_image_and_drops_none_of_the_subject(tiny_recording, capsys):
    subject_region.main([str(tiny_recording), "--frames", "3"])
    rows = [line.split("|")[1:-1] for line in capsys.readouterr().out.splitlines()[2:]]
    assert [row[0].strip() for row in rows] == [name for name in CAMERAS for _ in range(3)]
    for _, _, share, foreground, outside in rows:
        assert 0.1 < float(share) < 0.8 and int(foreground) > 0 and int(outside) == 0  # nothing else moves there
