"""python -m motionstereo.pipeline.warmup: a default run's numba kernels made (or loaded)."""

from __future__ import annotations

import subprocess
import sys

#: kernels every default run calls, by module (a fresh process has none of them loaded)
KERNELS = {
    "motionstereo.motion.dense_track": ["_prefilter", "_ncc_window", "_residuals",
                                        "_weighted_normal_equations"],
    "motionstereo.segment.threshold": ["_inlier_normal_equations_6",
                                       "_residuals_and_covariance_6", "_within",
                                       "_mahalanobis_kernel", "_hysteresis_kernel"],
    "motionstereo.stereo.cost.census": ["_hamming_volume"],
    "motionstereo.reconstruct.reproject": ["_reproject_kernel"],
    "motionstereo.pipeline.products": ["_png16_kernel", "_gather_vertices"],
    "motionstereo.pipeline.foreground": ["_gradient_products", "_lk_step",
                                         "_region_heights_f32", "_above_f32",
                                         "_half_area_kernel"],
    "motionstereo.pipeline.monocular": ["_mark_kernel"],
}

SCRIPT = f"""
import importlib, sys
from motionstereo.pipeline.warmup import main
assert main([]) == 0
missing = [f"{{m}}.{{k}}" for m, names in {KERNELS!r}.items() for k in names
           if not getattr(importlib.import_module(m), k).signatures]
print("missing:", missing)
sys.exit(1 if missing else 0)
"""


def test_warmup_runs_the_default_pipeline_and_makes_its_kernels() -> None:
    done = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    line = [ln for ln in done.stdout.splitlines() if "kernels of a default run" in ln]
    assert line and " 0 synthetic pairs" not in line[0], done.stdout
    assert "missing: []" in done.stdout
