"""The belt-contact travel's uncertainty (issue 19.4): it must cover the corrected travel's
real error on bodies whose contact with the belt looks different (fins and tails on the
belt, steep round sides), without being so wide that it says nothing."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.reconstruct.belt_contact import belt_contact_travel

Z_B = 1290.0


def _bodies(shape: tuple[int, int], *, steep: bool) -> np.ndarray:
    """True heights (mm) of two fish-like bodies: with thin tails on the belt and sloping
    sides, or round bodies cut by the belt whose sides rise steeply from it."""
    h, w = shape
    vv, uu = np.mgrid[0:h, 0:w].astype(float)
    heights = np.zeros(shape)
    for cx, cy, length, thick in [(120, 70, 160, 45.0), (280, 140, 120, 30.0)]:
        x = (uu - cx) / (length / 2)
        y = (vv - cy) / (0.12 * length)
        r2 = x**2 + y**2
        body = r2 < 1
        if steep:
            # an ellipse cut near its equator: the sides stand almost vertical at the rim
            heights[body] = np.maximum(heights[body], thick * np.sqrt(1 - r2[body]))
        else:
            heights[body] = np.maximum(heights[body], thick * (1 - r2[body]) ** 0.45)
            tail = (x < -1) & (x > -1.45) & (np.abs(y) < 0.3 + 1.2 * (-1 - x))
            heights[tail] = np.maximum(heights[tail], 2.0)
    return heights


#: How many sigma the real error may reach. Honest cases: 2. The known limit (steep round
#: sides matched almost without noise): the 3rd percentile sits ~8 mm above the belt (the rim
#: pixels' own heights), a flat floor whose spread does not show it, so the sigma understates
#: the error about 2x: allowed 4 there, so that it cannot get worse unseen.
_COVER = {(False, 0.05): 2.0, (False, 0.3): 2.0, (True, 0.3): 2.0, (True, 0.05): 4.0}


@pytest.mark.parametrize(("steep", "noise_px"), list(_COVER))
@pytest.mark.parametrize("bias", [0.01, 0.02])
def test_contact_travel_sigma_covers_its_error(steep: bool, bias: float,
                                               noise_px: float) -> None:
    heights = _bodies((200, 400), steep=steep)
    mask = heights > 0
    travel_true = 128.0
    used = travel_true * (1 + bias)  # measured on the objects: too long
    errors, sigmas = [], []
    for seed in range(4):
        disparity = travel_true * Z_B / (Z_B - heights)
        disparity = disparity + np.random.default_rng(seed).normal(0, noise_px, heights.shape)
        seen = Z_B - Z_B * used / disparity
        c = belt_contact_travel(seen, mask, used, Z_B)
        assert c.applied and np.isfinite(c.travel_sigma_px) and c.travel_sigma_px > 0
        assert c.floor_sigma_mm > 0
        errors.append(c.travel_px - travel_true)
        sigmas.append(c.travel_sigma_px)
    errors, sigmas = np.abs(errors), np.asarray(sigmas)
    # honest: the real error is within 2 sigma (it is set by the shapes, not by chance),
    # 4 for the known limit
    cover = _COVER[(steep, noise_px)]
    assert np.all(errors <= cover * sigmas), (errors, sigmas)
    # and informative: far below the objects' own bias (1-2 % of the travel, 1.3-2.6 px)
    assert np.all(sigmas < 0.4 * bias * travel_true), sigmas


def test_no_sigma_when_the_travel_is_kept() -> None:
    heights = np.zeros((100, 100))
    heights[20:80, 20:80] = 80.0
    disparity = 100.0 * Z_B / (Z_B - heights)
    seen = Z_B - Z_B * 101.0 / disparity
    c = belt_contact_travel(seen, heights > 0, 101.0, Z_B)
    assert not c.applied and np.isnan(c.travel_sigma_px)
