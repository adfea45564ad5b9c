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
