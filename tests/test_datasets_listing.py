"""``datasets.listing``: what a HumanEva-I-layout folder holds, read by the frames that decode."""

import pytest

from mmocap.datasets.listing import list_trials
from mmocap.datasets.synthetic import generate_sequence
from mmocap.errors import MmocapError


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("listing")
    generate_sequence(root, "S2", "Walking", n_frames=10, seed=0, cameras=["BW1", "C1"], image_scale=0.25)
    return root


def test_a_synthetic_trial_is_listed_in_humaneva_camera_order(root):
    (listing,) = list_trials(root)
    assert (listing.subject, listing.trial, listing.ground_truth) == ("S2", "Walking_1", "synthetic")
    assert list(listing.frames) == ["C1", "BW1"]  # C before BW, as HumanEva orders them
    assert all(claimed == decodable == 10 for claimed, decodable in listing.frames.values())
    assert listing.truncated == [] and "TRUNCATED" not in listing.line()


def test_a_cut_video_is_listed_as_truncated(root, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    video = copy / "S2" / "Image_Data" / "Walking_1_(C1).avi"
    video.write_bytes(video.read_bytes()[: video.stat().st_size // 2])
    (listing,) = list_trials(copy)
    claimed, decodable = listing.frames["C1"]
    assert claimed == 10 and decodable < 10
    assert f"TRUNCATED (C1 {decodable} of 10 frames decode)" in listing.line()


def test_a_missing_root_is_named(tmp_path):
    with pytest.raises(MmocapError, match=r"nowhere: not a folder$"):
        list_trials(tmp_path / "nowhere")


def test_a_trial_missing_a_calibration_or_a_background_is_marked(root, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    (copy / "S2" / "Calibration_Data" / "C1.cal").unlink()
    (copy / "S2" / "Background" / "Background_1_(BW1).avi").unlink()
    (listing,) = list_trials(copy)
    assert listing.missing == ("Calibration_Data/C1.cal", "Background/Background_1_(BW1).avi")
    assert listing.line().endswith("synthetic  MISSING Calibration_Data/C1.cal, Background/Background_1_(BW1).avi")
    (copy / "S2" / "Sync_Data" / "Walking_1_(BW1).ofs").unlink()
    assert list_trials(copy)[0].missing[-1] == "Sync_Data/Walking_1_(BW1).ofs"
    (complete,) = list_trials(root)
    assert complete.missing == () and "MISSING" not in complete.line()


def test_the_camera_whose_video_is_short_is_named(root, tmp_path):
    import shutil

    from mmocap.datasets.synthetic import generate_sequence

    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    other = tmp_path / "other"
    generate_sequence(other, "S2", "Walking", n_frames=12, seed=0, cameras=["C1"], image_scale=0.25)
    shutil.copy(other / "S2" / "Image_Data" / "Walking_1_(C1).avi", copy / "S2" / "Image_Data" / "Walking_1_(C1).avi")
    (listing,) = list_trials(copy)
    assert listing.short == ["BW1 10"] and listing.truncated == []  # whole, but shorter than C1's
    assert "2 cameras (C1 BW1)  12 frames (SHORT: BW1 10 frames)  synthetic" in listing.line()
