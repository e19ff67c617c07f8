"""The vehicle as data and equations: the paper's cases and figures (paper), parameter sets
(parameters; the TOML files are in quadfmu/parameter_sets/), the vehicle as the controllers
see it (vehicle: the mixer, hover speed, state names, formulations, vehicle()), the numpy
reference model that is the C core's oracle (reference, rotations), its linearisation, the
inverse motor model and the sensor models. Nothing here runs an FMU."""
