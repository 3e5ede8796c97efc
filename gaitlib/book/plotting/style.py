"""Shared figure style: one colour per method and per side, the same in every chapter.

As in the thesis: force plates black, CFP red, STA green, contact model blue. Left side blue,
right side orange in per-side plots.
"""

COLORS = {"plates": "black", "cfp": "tab:red", "sta": "tab:green", "contact": "tab:blue",
          "ida": "tab:blue", "c3d": "black", "plate_events": "tab:purple",
          "foot_velocity": "tab:olive", "pig": "tab:gray", "ours": "tab:red",
          "measured": "black", "simulated": "tab:red", "natural": "tab:purple", "pinocchio": "tab:cyan",
          "stance": "tab:red", "swing": "tab:blue"}
SIDE_COLORS = {"left": "tab:blue", "right": "tab:orange"}

__all__ = [
    "COLORS",
    "SIDE_COLORS",
    "shade_double",
]


def shade_double(ax, phases, t0, t1):
    for ph in phases:
        if ph.kind == "double" and ph.end_s > t0 and ph.start_s < t1:
            ax.axvspan(max(ph.start_s, t0), min(ph.end_s, t1), color="0.9", zorder=0)
