/*
 * The scalar steppers of the batch library (quad_scalar.c): one lane at a time through the
 * scalar core, the batch library's "scalar" integrator, and what the lane steppers
 * (quad_lanes.c) fly the kinds of vehicle with that they have no vectorised loop for.
 */
#ifndef QUAD_SCALAR_H
#define QUAD_SCALAR_H

#include "quad_lane_block.h"

QuadLaneStepper quad_lanes_one_by_one;
QuadLaneEuler quad_lanes_euler_one_by_one;
QuadLaneOutputs quad_lanes_outputs_one_by_one;

#endif
