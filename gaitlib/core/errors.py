"""The error and warning classes shared by every gaitlib module.

Everything gaitlib refuses raises a subclass of :class:`GaitlibError`, with a one-line message
naming the file, marker, frame, plate or parameter at fault; the command line catches this one
class and exits with status 2. The specific classes keep the built-in base they had before
(``ValueError``, ``KeyError``, ``RuntimeError``), so existing ``except ValueError`` clauses keep
working. Problems that do not invalidate the result are :class:`GaitlibWarning` (a
``UserWarning``) naming the problem.

The table "what gaitlib refuses and why" in the README lists every case.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "EventError",
    "GaitlibError",
    "GaitlibWarning",
    "OutputError",
    "ParameterError",
    "PlateAssignmentError",
    "PlausibilityError",
    "C3DError",
    "C3DReadError",
    "C3DFileError",
    "MissingMarkersError",
    "MarkerGapError",
    "UnitError",
    "ForcePlateError",
    "MissingSubjectDataError",
]


class GaitlibError(Exception):
    """Base class of every error gaitlib raises on bad input (the CLI exits 2 on it)."""


class GaitlibWarning(UserWarning):
    """A suspicious input that gaitlib accepts but reports (e.g. a plate force spike)."""


class ParameterError(GaitlibError, ValueError):
    """An option or argument has an invalid value (zero, negative, NaN, unknown name)."""


class PlausibilityError(GaitlibError, ValueError):
    """A value is outside the human range or contradicts another measurement (subject mass
    against the plates' weight, height, pelvis height, segment lengths): the message names
    the value, its likely cause and what was measured instead."""


class EventError(GaitlibError, ValueError):
    """No usable gait events (none stored and none detected, e.g. a trial shorter than a step)."""


class PlateAssignmentError(GaitlibError, ValueError):
    """Force plates cannot be assigned to the feet (each contact to one foot)."""


class OutputError(GaitlibError, OSError):
    """The output directory cannot be used (not a directory, not writable, or already holds
    outputs and overwriting was not asked for)."""


class C3DError(GaitlibError, ValueError):
    """Base class of everything this module rejects."""


class C3DReadError(C3DError):
    """The file is not a readable C3D file (wrong format or truncated)."""


class C3DFileError(GaitlibError, FileNotFoundError):
    """The input path is not a C3D file at all: missing, a directory, or not a regular file
    (``/dev/null``). A ``FileNotFoundError`` (so an ``OSError``), as :func:`load_trial` raised
    before for every such path."""


class MissingMarkersError(C3DError):
    """Required marker labels are absent; ``missing`` lists them (those not in the file, then
    ``empty``: those in the file whose trajectory has no sample in the whole trial, named as
    such because a label that is there but empty is a different mistake from a missing one)."""

    def __init__(self, path: Path | str, missing: Sequence[str], empty: Sequence[str] = ()):
        self.empty = tuple(empty)
        self.missing = tuple(missing) + self.empty
        parts = []
        if self.empty:
            parts.append(f"{', '.join(self.empty)} {'is' if len(self.empty) == 1 else 'are'} in the file but "
                         "empty (no sample in the whole trial)")
        if missing:
            parts.append(f"missing required markers: {', '.join(missing)}")
        super().__init__(f"{path}: {'; '.join(parts)}")


class MarkerGapError(C3DError):
    """A marker has a gap longer than allowed; ``gaps`` maps label → [(first, last)] frames."""

    def __init__(self, path: Path | str, gaps: dict[str, list[tuple[int, int]]], limit: int):
        self.gaps = gaps
        desc = "; ".join(
            f"{label} frames {', '.join(f'{a}-{b}' for a, b in spans)}" for label, spans in gaps.items()
        )
        super().__init__(
            f"{path}: marker gaps that cannot be filled (longer than {limit} frames or at the "
            f"start/end of the trial): {desc}"
        )


class UnitError(C3DError):
    """A unit string in the file is not one this module knows how to convert."""


class ForcePlateError(C3DError):
    """Force-plate parameters are missing or inconsistent."""


class MissingSubjectDataError(C3DError):
    """Subject metadata (e.g. body mass) needed by a computation is not in the file."""
