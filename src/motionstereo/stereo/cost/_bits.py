"""Bit helpers for numba kernels (defined in :mod:`._kernels`, beside their users)."""

from __future__ import annotations

from motionstereo.stereo.cost._kernels import popcount64 as popcount64
