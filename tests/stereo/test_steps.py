"""The steps of DenseMatcher.match (stereo/steps.py): the SGM route, each step on its own."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from motionstereo.stereo import result as vbits
from motionstereo.stereo import steps
from motionstereo.stereo.cost import make_cost
from motionstereo.stereo.matcher import DenseMatcher, MatcherConfig, get_preset
from tests.helpers.stereo_pairs import synthetic_pair

STEREO = Path(__file__).resolve().parents[2] / "src/motionstereo/stereo"


@pytest.mark.parametrize(
    ("changes", "route"),
    [
        ({}, "fused"),
        ({"sgm_paths": 8, "p2_gamma": 10.0}, "fused"),
        ({"agg_after_iterations": 1}, "separate"),
        ({"sgm_rule": "zbontar"}, "zbontar"),
        ({"sgm_rule": "zbontar", "agg_after_iterations": 1}, "zbontar"),
        ({"sgm_paths": 0}, "none"),
        ({"sgm_paths": 0, "agg_after_iterations": 2}, "none"),
    ],
)
def test_sgm_route(changes: dict, route: str) -> None:
    assert steps.sgm_route(MatcherConfig(**changes)) == route


def test_steps_composed_by_hand_equal_match() -> None:
    left, right, _ = synthetic_pair(64, 128, 6.4, 0.0, seed=5)
    cfg = get_preset("motion")
    got = DenseMatcher(cfg).match(left, right, min_disparity=0, num_disparities=16)
    cost = make_cost(cfg.cost, **dict(cfg.cost_params))
    vol = steps.cost_volume(
        cost, cost.features(left), cost.features(right), 0, 16, left.shape, cfg
    )
    assert vol.shape == (64, 128, 16)
    assert (vol[:, :3, 3] == round(0.3 * cost.invalid_cost)).all()  # border cost written
    none, wta = steps.regularise(vol, left, right, 0, cfg)
    assert none is None and wta is not None  # the fused route took the winners
    unlocked = get_preset("motion-unlocked")
    refit = steps.subpixel_from_cost(wta, vol, 0, unlocked)  # the fit to the census cost
    assert np.array_equal(refit.index, wta.index)
    inner = np.s_[8:-8, 24:-8]
    assert abs(np.median(refit.disparity_px[inner]) - 6.4) < abs(
        np.median(wta.disparity_px[inner]) - 6.4
    )
    assert steps.subpixel_from_cost(wta, vol, 0, cfg) is wta  # motion: the SGM fit
    validity = steps.validate(steps.range_flags(wta, 0, 16), wta, 0, 16, cfg)
    out = steps.filter_disparity(
        steps.refine_disparity(wta.disparity_px, validity, left, right, cfg), left, cfg
    )
    conf = steps.confidence_map(wta.margin, out, validity.flags)
    assert np.array_equal(out, got.disparity_px, equal_nan=True)
    assert np.array_equal(conf, got.confidence)
    assert np.array_equal(validity.flags, got.validity)
    assert ((validity.flags & vbits.VALID) != 0).mean() > 0.9
    # the other routes give the volume, and no winners
    same, none = steps.regularise(vol, left, right, 0, cfg.replace(sgm_paths=0))
    assert same is vol and none is None
    summed, none = steps.regularise(vol, left, right, 0, cfg.replace(agg_after_iterations=1))
    assert none is None and summed.shape == vol.shape and summed.dtype == np.float32
    assert steps.winners(summed, 0, cfg).disparity_px.shape == (64, 128)


def test_timings_of_every_step() -> None:
    left, right, _ = synthetic_pair(48, 96, 4.0, 0.0, seed=1)
    res = DenseMatcher("default").match(left, right, min_disparity=0, num_disparities=16)
    assert list(res.timings_s) == [
        "features", "cost", "aggregate", "sgm", "wta", "validate", "refine"
    ]
    assert all(v >= 0 for v in res.timings_s.values())


def test_no_stereo_function_over_100_lines_outside_numba_kernels() -> None:
    long = []
    for path in sorted(STEREO.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef):
                jit = any("jit" in ast.dump(d) for d in node.decorator_list)
                if not jit and node.end_lineno - node.lineno + 1 > 100:
                    long.append(f"{path.name}:{node.lineno} {node.name}")
    assert long == []
