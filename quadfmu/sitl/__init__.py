"""Software in the loop: the model as ArduPilot's JSON SITL physics backend (docs/sitl.md).

- protocol.py: ArduPilot's servo packets in, its JSON state lines out;
- frames.py: the model's frames (E up, B along the thrust) against NED and FRD, and which
  servo drives which rotor;
- plant.py: the FMU stepped one frame at a time;
- bridge.py: the UDP loop in lock-step, its counters and recordings;
- command.py: `quadfmu sitl`; f450.parm: ArduCopter's parameters for the f450 set.

Importing this package imports none of them.
"""
