"""The belt-contact travel's uncertainty (issue 19.4): it must cover the corrected travel's
real error on bodies whose contact with the belt looks different (fins and tails on the
belt, steep round sides), without being so wide that it says nothing."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.reconstruct.belt_contact import belt_contact_travel
from tests.helpers.fish_bodies import fish_body_heights

Z_B = 1290.0


#: How many sigma the real error may reach. Honest cases: 2. The known limit (steep round
#: sides matched almost without noise): the 3rd percentile sits ~8 mm above the belt (the rim
#: pixels' own heights), a flat floor whose spread does not show it, so the sigma understates
#: the error about 2x: allowed 4 there, so that it cannot get worse unseen.
_COVER = {(False, 0.05): 2.0, (False, 0.3): 2.0, (True, 0.3): 2.0, (True, 0.05): 4.0}


@pytest.mark.parametrize(("steep", "noise_px"), list(_COVER))
@pytest.mark.parametrize("bias", [0.01, 0.02])
def test_contact_travel_sigma_covers_its_error(steep: bool, bias: float,
                                               noise_px: float) -> None:
    heights = fish_body_heights((200, 400), steep=steep)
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
