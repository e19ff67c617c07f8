"""The native batch path: many flights at once through the FMU's own physics source, no
Python call per step (run.py says how), and the gym environment over it (gym.py).

    library.py  the native library: its row layout from the table, loading it, its ISAs
    rows.py     what a batch is given, checked and packed into the library's rows
    run.py      run_batch and its result
"""

from __future__ import annotations

from quadfmu.batch.library import DISTURBANCE_NAMES as DISTURBANCE_NAMES
from quadfmu.batch.library import INITIAL_NAMES as INITIAL_NAMES
from quadfmu.batch.library import N_INPUTS as N_INPUTS
from quadfmu.batch.library import OUTPUT_NAMES as OUTPUT_NAMES
from quadfmu.batch.library import PARAMETER_NAMES as PARAMETER_NAMES
from quadfmu.batch.library import SHARED_INITIAL as SHARED_INITIAL
from quadfmu.batch.library import SHARED_INPUTS as SHARED_INPUTS
from quadfmu.batch.library import SHARED_PARAMS as SHARED_PARAMS
from quadfmu.batch.library import STOP_REASONS as STOP_REASONS
from quadfmu.batch.library import BatchLibraryError as BatchLibraryError
from quadfmu.batch.library import available_isas as available_isas
from quadfmu.batch.library import ensure_library as ensure_library
from quadfmu.batch.library import loaded_library as loaded_library
from quadfmu.batch.rows import parameter_defaults as parameter_defaults
from quadfmu.batch.run import MAX_SUBSTEPS_PER_STEP as MAX_SUBSTEPS_PER_STEP
from quadfmu.batch.run import BatchResult as BatchResult
from quadfmu.batch.run import run_batch as run_batch
from quadfmu.checks import positive_number as positive_option  # noqa: F401 - its name before checks.py
