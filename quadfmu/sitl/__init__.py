"""Software in the loop: the model as ArduPilot's JSON SITL physics backend (docs/sitl.md).

- protocol.py: ArduPilot's servo packets in, its JSON state lines out;
- frames.py: the model's frames (E up, B along the thrust) against NED and FRD, and which
  servo drives which rotor;
- plant.py: the FMU stepped one frame at a time;
- bridge.py: the UDP loop in lock-step, its counters and recordings;
- native.py: the frame and the loop in C (fmu_src/batch/quad_sitl.c, in the batch library);
- instances.py: ArduPilot instance numbers for several SITLs on one machine;
- f450.parm: ArduCopter's parameters for the f450 set (parm_path below).

The command line, `quadfmu sitl`, is quadfmu/cli/sitl.py. Importing this package imports none
of the modules above.
"""

from pathlib import Path


def parm_path() -> Path:
    """The ArduPilot parameter file shipped for the f450 set."""
    return Path(__file__).with_name("f450.parm")
