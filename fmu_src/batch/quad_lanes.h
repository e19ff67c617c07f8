/*
 * The lane steppers (quad_lanes.c), one per instruction set the build compiled, over the lane
 * blocks of quad_lane_block.h; quad_batch.c's dispatcher picks the widest the CPU runs.
 */
#ifndef QUAD_LANES_H
#define QUAD_LANES_H

#include "quad_lane_block.h"

QuadLaneStepper quad_lanes_step_baseline;
QuadLaneEuler quad_lanes_euler_baseline;
QuadLaneOutputs quad_lanes_outputs_baseline;
#if defined(__x86_64__) || defined(_M_X64)
#define QUAD_LANES_X86 1
QuadLaneStepper quad_lanes_step_avx2;
QuadLaneStepper quad_lanes_step_avx512;
QuadLaneEuler quad_lanes_euler_avx2;
QuadLaneEuler quad_lanes_euler_avx512;
QuadLaneOutputs quad_lanes_outputs_avx2;
QuadLaneOutputs quad_lanes_outputs_avx512;
#endif

#endif
