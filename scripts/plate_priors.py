"""Plate-free backgrounds against the true silhouettes: which person prior gives the best masks.

Usage::

    python scripts/plate_priors.py results/sweeps/recordings/runs/*arm-refined* [--step 15] [--out FILE]

Each argument is a finished run of a synthetic recording (``mmocap synth --recording``) made
without keypoints and refined once (``background.refine_passes: 1``, the sweep's ``refined``
arm): its sequence's ``ground_truth/silhouettes`` are the truth and its ``previous-pass`` folder
the first pass's tracked body. For every camera, the background is fitted on the run's sampled frames
(:func:`mmocap.plate.sample_frames`, as the tracker samples them) with each person prior left out,
and the masks of every ``--step``-th frame (raw geometry, as the truth is) are compared with the
true silhouettes. The priors:

- ``none``: nothing left out (a per-pixel model of the recording as it is);
- ``cylinder``: the keypoint-free first pass's standing cylinder (:func:`mmocap.plate.background_frames`);
- ``cylinder + grabcut``: its masks cut again by OpenCV's GrabCut inside the region the cylinder
  covered (a colour model of the person against the room), seeded by them: pixels the background
  was seen behind keep their label, the others are only probable;
- ``hull``: ``background.hull_prior`` (:func:`mmocap.plate.hull_exclusions`), the cylinder
  narrowed to the visual hull of its masks: a multi-view prior as tight as the person, without a
  tracked body;
- ``tracked``: the first pass's tracked body, dilated (:class:`mmocap.plate.TrackedBody`), without
  the pixels it always covered marked as foreground;
- ``tracked + certain``: the same with them, which is what a refined run sees (without its region
  gate, which drops foreground far from the body and changes no figure here);
- ``truth + certain``: the true silhouettes dilated as much, the ceiling of a tracked-body prior.

Prints (or writes to ``--out``) a Markdown table of the mean IoU, precision and recall over the
cameras and frames, per sequence and prior.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mmocap import atomic, plate  # noqa: E402
from mmocap.background import MIN_UNCOVERED, HorprasertModel  # noqa: E402
from mmocap.datasets.synthetic import read_true_masks  # noqa: E402
from mmocap.inputs import PREVIOUS_PASS, open_run  # noqa: E402
from mmocap.run_folder import read_poses  # noqa: E402
from mmocap.silhouette import MaskExtractor  # noqa: E402

PRIORS = ("none", "cylinder", "cylinder + grabcut", "hull", "tracked", "tracked + certain", "truth + certain")
#: GrabCut's iterations, and the margin (a share of the image height) around the cylinder's region.
GRABCUT_ITERATIONS, GRABCUT_MARGIN = 3, 0.03


def true_silhouettes(folder: Path, camera) -> dict[int, np.ndarray]:
    """Frame number -> ``(H, W) bool`` true silhouette at the camera's working size."""
    numbers, masks = read_true_masks(folder / "ground_truth" / "silhouettes" / f"{camera.name}.npz")
    size = (camera.width, camera.height)
    return {int(n): cv2.resize(m.astype(np.uint8), size, interpolation=cv2.INTER_AREA) > 0 for n, m in zip(numbers, masks)}


def mask_scores(mask: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``(3,)``: the IoU, precision and recall of a ``mask`` against the ``truth`` (both ``(H, W) bool``)."""
    both = np.count_nonzero(mask & truth)
    return np.array([both / max(np.count_nonzero(mask | truth), 1), both / max(np.count_nonzero(mask), 1),
                     both / max(np.count_nonzero(truth), 1)])


def grabcut(image: np.ndarray, mask: np.ndarray, region: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """``mask (H, W) bool`` cut again by GrabCut inside ``region``: outside it background; inside,
    where ``seen`` (the background was seen there) the mask's label is certain, elsewhere probable."""
    rows, cols = np.nonzero(region)
    if len(rows) == 0:
        return mask
    colour = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    pad = 8  # a rim of background around the region, for the background's colour model
    box = (slice(max(rows.min() - pad, 0), rows.max() + 1 + pad), slice(max(cols.min() - pad, 0), cols.max() + 1 + pad))
    labels = np.full(region[box].shape, cv2.GC_BGD, np.uint8)
    inside, foreground, certain = region[box], mask[box], seen[box]
    labels[inside] = np.where(foreground[inside], cv2.GC_PR_FGD, cv2.GC_PR_BGD)
    labels[inside & certain] = np.where(foreground[inside & certain], cv2.GC_FGD, cv2.GC_BGD)
    if not (inside & foreground).any() or inside.all():  # nothing to cut, or no background to model
        return mask
    models = np.zeros((1, 65)), np.zeros((1, 65))
    cv2.grabCut(np.ascontiguousarray(colour[box]), labels, None, *models, GRABCUT_ITERATIONS, cv2.GC_INIT_WITH_MASK)
    cut = np.zeros_like(mask)
    cut[box] = (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)
    return cut


def _prior(prior: str, sequence, settings, camera: int, truth: dict, tracked):
    """``(frames (N, H, W[, 3]), exclude (N, H, W), certain (H, W) or None)`` of one prior for one camera."""
    sequence.tracked_body = None if prior in ("none", "cylinder", "cylinder + grabcut", "hull") else tracked
    settings = settings.model_copy(update={"hull_prior": prior == "hull"})
    frames, exclude, certain = plate.background_frames(sequence, camera, settings)
    if prior == "none":
        return frames, np.zeros_like(exclude), None
    if prior == "tracked":
        return frames, exclude, None
    if prior == "truth + certain":
        numbers = plate.sample_frames(sequence, camera, settings.background_frames, tracked.frames)[0]
        exclude, radius = plate.dilated_priors([truth[int(n)] for n in numbers])
        return frames, exclude, plate.certain_foreground(exclude, radius)
    return frames, exclude, certain


def sequence_scores(run: Path, step: int) -> dict[str, tuple[float, float, float]]:
    """Prior -> (IoU, precision, recall), means over the cameras and every ``step``-th frame."""
    inputs = open_run(run)
    sequence, settings = inputs.sequence, inputs.config.background
    folder = Path(inputs.config.sequence.root)
    previous = read_poses(run / PREVIOUS_PASS)
    tracked = plate.TrackedBody(inputs.body, sequence.cameras, previous.frames, previous.poses)
    truths = [true_silhouettes(folder, cam) for cam in sequence.cameras]
    wanted = {int(f) for f in sequence.frames[::step]}
    extractors, cut_regions = {}, {}
    for prior in PRIORS:
        for c in range(len(sequence.cameras)):
            frames, exclude, certain = _prior(prior, sequence, settings, c, truths[c], tracked)
            if prior == "cylinder + grabcut":  # the cylinder's masks, cut again
                margin = max(2, int(GRABCUT_MARGIN * exclude.shape[1]))
                region = plate.dilated(exclude.any(axis=0), margin)
                cut_regions[c] = (region, (~exclude).sum(axis=0) >= MIN_UNCOVERED)
                extractors[prior, c] = extractors["cylinder", c]
                continue
            model = HorprasertModel.fit(frames, settings.detection_rate, exclude=exclude)
            extractors[prior, c] = MaskExtractor(model, erode=settings.erode, grey_shadows=settings.grey_shadows,
                                                 certain=certain)
    sums = {prior: np.zeros(3) for prior in PRIORS}
    count = 0
    for number, images in sequence.iter_images():
        if number not in wanted:
            continue
        for c, image in enumerate(images):
            truth = truths[c][number]
            count += 1
            for prior in PRIORS:
                mask = extractors[prior, c](image)
                if prior == "cylinder + grabcut":
                    mask = grabcut(image, mask, *cut_regions[c])
                sums[prior] += mask_scores(mask, truth)
    return {prior: tuple(sums[prior] / count) for prior in PRIORS}


def markdown(results: dict[str, dict[str, tuple[float, float, float]]]) -> str:
    """One row per sequence, IoU / precision / recall per prior, and their means."""
    lines = ["| sequence | " + " | ".join(PRIORS) + " |", "| --- |" + " ---: |" * len(PRIORS)]
    for name, scores in results.items():
        lines.append(f"| {name} | " + " | ".join("{:.3f} / {:.3f} / {:.3f}".format(*scores[p]) for p in PRIORS) + " |")
    means = {p: np.mean([scores[p] for scores in results.values()], axis=0) for p in PRIORS}
    lines.append("| **mean** | " + " | ".join("**{:.3f}** / {:.3f} / {:.3f}".format(*means[p]) for p in PRIORS) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="refined keypoint-free runs of synthetic recordings")
    parser.add_argument("--step", type=int, default=15, help="score every STEP-th frame (default 15)")
    parser.add_argument("--out", type=Path, help="write the table here instead of printing it")
    args = parser.parse_args()
    results = {}
    for run in args.runs:
        if not (run / PREVIOUS_PASS / "poses.csv").is_file():
            raise SystemExit(f"error: {run / PREVIOUS_PASS}: no previous pass; is this a refined run?")
        name = open_run(run).sequence.name
        results[name] = sequence_scores(run, args.step)
        print(f"{name}: " + ", ".join(f"{p} {s[0]:.3f}" for p, s in results[name].items()), file=sys.stderr, flush=True)
    text = ("Mask IoU / precision / recall against the true silhouettes, means over the cameras and every "
            f"{args.step}th frame\n\n" + markdown(results) + "\n")
    if args.out is None:
        print(text)
    else:
        atomic.write_text(args.out, text)


if __name__ == "__main__":
    main()
