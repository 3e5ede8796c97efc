"""Reading what a lab records: C3D files into SI arrays in the lab frame, force plates, the
plausibility checks on the input, and the data fetch.

Modules: :mod:`~gaitlib.io.c3d` (the file itself: parameters, rates, units),
:mod:`~gaitlib.io.forceplates` (plate types 1–4 → wrench on the subject),
:mod:`~gaitlib.io.checks` (human ranges, plate sanity), :mod:`~gaitlib.io.trial`
(:func:`load_trial` → :class:`Trial`), :mod:`~gaitlib.io.data` (checksummed download of the
book's trials, verification of the vendored BTK walks). The reader's public names are re-exported here (``from gaitlib.io import
load_trial``).

May import: :mod:`gaitlib.core`, :mod:`gaitlib.protocols` (the pelvis markers that give the
lab axes).
Must not import: :mod:`gaitlib.body` or anything above it.
"""

from gaitlib.core.errors import C3DError, C3DReadError, ForcePlateError, MarkerGapError, UnitError
from gaitlib.core.errors import MissingMarkersError, MissingSubjectDataError
from gaitlib.io.forceplates import ForcePlate, load_plates
from gaitlib.io.trial import GaitEvent, ModelOutput, SubjectInfo, Trial, load_trial

__all__ = [
    "C3DError",
    "C3DReadError",
    "ForcePlate",
    "ForcePlateError",
    "GaitEvent",
    "MarkerGapError",
    "MissingMarkersError",
    "MissingSubjectDataError",
    "ModelOutput",
    "SubjectInfo",
    "Trial",
    "UnitError",
    "load_plates",
    "load_trial",
]
