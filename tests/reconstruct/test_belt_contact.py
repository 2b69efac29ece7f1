"""Belt-contact baseline: objects measured with a travel biased by their height are put back
on the belt."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.reconstruct.belt_contact import belt_contact_travel
from tests.helpers.fish_bodies import fish_body_heights

Z_B = 1290.0


def _heights_seen_with(travel_used: float, travel_true: float, heights: np.ndarray,
                       noise_px: float, seed: int = 0) -> np.ndarray:
    """Heights a pipeline computes from the true disparities with a wrong travel."""
    disparity = travel_true * Z_B / (Z_B - heights)
    disparity = disparity + np.random.default_rng(seed).normal(0, noise_px, heights.shape)
    return Z_B - Z_B * travel_used / disparity


@pytest.mark.parametrize("bias", [0.008, 0.015, 0.03])
def test_objects_travel_bias_is_removed(bias: float) -> None:
    heights = fish_body_heights()
    mask = heights > 0
    travel_true = 130.0
    seen = _heights_seen_with(travel_true * (1 + bias), travel_true, heights, noise_px=0.15)
    before = np.median((seen - heights)[mask])
    assert before < -8.0  # the bias puts the fish 10-40 mm too low
    c = belt_contact_travel(seen, mask, travel_true * (1 + bias), Z_B)
    assert c.applied and c.floor_height_mm < 0
    assert c.travel_px == pytest.approx(travel_true, rel=0.0025)
    fixed = Z_B - Z_B * c.travel_px / (travel_true * Z_B / (Z_B - heights))
    assert abs(np.median((fixed - heights)[mask])) < 3.5


def test_hidden_contact_and_few_pixels_leave_the_travel() -> None:
    """A box seen from straight above shows only its top: the floor reads above the belt."""
    heights = np.zeros((100, 100))
    heights[20:80, 20:80] = 80.0
    mask = heights > 0
    seen = _heights_seen_with(101.0, 100.0, heights, noise_px=0.05)
    c = belt_contact_travel(seen, mask, 101.0, Z_B)
    assert not c.applied and c.travel_px == 101.0 and c.floor_height_mm > 60
    assert "above the belt" in c.reason
    few = belt_contact_travel(seen, mask & (np.arange(100) < 21)[:, None], 101.0, Z_B)
    assert not few.applied and "object pixels" in few.reason
    with pytest.raises(InputError):
        belt_contact_travel(seen, mask[:50], 101.0, Z_B)
    with pytest.raises(InputError):
        belt_contact_travel(seen, mask, 0.0, Z_B)


@pytest.mark.slow
def test_pyramid_on_a_plain_belt_end_to_end(tmp_path) -> None:
    """The lab pyramid on a belt without texture: its travel, measured on the pyramid, reads
    it ~40 mm low; its sloping sides reach the belt, so belt contact recovers the heights
    (the floor extrapolated along the sides, whose heights spread evenly from the belt up)."""
    from motionstereo.evaluate.reconstruction import evaluate_run
    from motionstereo.pipeline.monocular import PipelineConfig
    from motionstereo.pipeline.run import make_segmenter_for, run_clip
    from motionstereo.synth.truth import true_belt_geometry
    from tests.helpers.pipeline_runs import PLAIN_BELT, render_preset

    clip = render_preset(tmp_path / "clip", "lab-sd", frames=12, belt=PLAIN_BELT)
    geometry = true_belt_geometry(clip)
    medians = {}
    for mode in ("auto", "off"):
        out = tmp_path / mode
        run_clip(clip / "clip.mp4", geometry, out,
                 config=PipelineConfig(belt_contact=mode, write_clouds=False),
                 segmenter=make_segmenter_for("threshold", geometry))
        medians[mode] = evaluate_run(out, clip, cloud_pairs=0)["height_error_objects"]["median_mm"]
    assert medians["off"] < -25.0
    # -3.86 mm with the 3rd percentile (it sits up the sloping sides); the pyramid's sides
    # span 21-32 px at its feet, so the floor is extrapolated along them: -1.76 mm
    assert abs(medians["auto"]) < 3.0
