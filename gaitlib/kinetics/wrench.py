"""Wrench algebra: a force and a moment about a stated point.

A wrench here is a pair (force ``F`` (…, 3) in N, moment ``M`` (…, 3) in N·m about a stated
point), both in the lab frame, exerted by the ground on the subject. Time series have shape
``(n_frames, 3)``; points may be fixed ``(3,)`` or moving ``(n_frames, 3)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Wrench"]


@dataclass(frozen=True)
class Wrench:
    """Force and moment about ``point_m``, lab frame; arrays of shape (n, 3) (or (3,))."""

    force_N: np.ndarray
    moment_Nm: np.ndarray
    point_m: np.ndarray

    def at(self, point_m: np.ndarray) -> Wrench:
        """The same wrench with its moment taken about another point:
        ``M_B = M_A + (A − B) × F``."""
        point_m = np.asarray(point_m, dtype=float)
        moment = self.moment_Nm + np.cross(self.point_m - point_m, self.force_N)
        return Wrench(self.force_N, moment, np.broadcast_to(point_m, np.shape(self.force_N)).copy())

    def __add__(self, other: Wrench) -> Wrench:
        o = other.at(self.point_m)
        return Wrench(self.force_N + o.force_N, self.moment_Nm + o.moment_Nm, self.point_m)

    def __sub__(self, other: Wrench) -> Wrench:
        o = other.at(self.point_m)
        return Wrench(self.force_N - o.force_N, self.moment_Nm - o.moment_Nm, self.point_m)

    def scaled(self, s: np.ndarray) -> Wrench:
        """Each frame's force and moment multiplied by ``s`` (n,) (moment point unchanged)."""
        s = np.asarray(s, dtype=float)[..., None]
        return Wrench(self.force_N * s, self.moment_Nm * s, self.point_m)

    def select(self, idx) -> Wrench:
        pt = self.point_m if np.ndim(self.point_m) == 1 else self.point_m[idx]
        return Wrench(self.force_N[idx], self.moment_Nm[idx], pt)

    @property
    def vector(self) -> np.ndarray:
        """``(…, 6)`` = [Fx, Fy, Fz, Mx, My, Mz]."""
        return np.concatenate([self.force_N, self.moment_Nm], axis=-1)
