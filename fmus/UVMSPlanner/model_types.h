/*
 * model_types.h - UVMSPlanner: glue structs. The generated ModelData embeds the core's
 * uvms_segment array, uvms_ee_options and the planner's uvms_params directly.
 */
#ifndef UVMS_PLANNER_MODEL_TYPES_H
#define UVMS_PLANNER_MODEL_TYPES_H

#include "uvms_core.h"

typedef struct {
    double xi_d[UVMS_MAX_N], xidot_d[UVMS_MAX_N], xiddot_d[UVMS_MAX_N];
    double ee_d[3];         /* end-effector position of xi_d, NED */
    double distance, alpha; /* end-effector mode diagnostics */
} planner_outputs;

typedef struct {
    double goal[3];    /* NED, or an offset from the initial end-effector position */
    int goal_relative; /* 1: goal is an offset */
    double t0, T;
} planner_ee;

typedef struct {
    uvms_chain chain; /* for ee_d */
    uvms_traj_planner traj;
    uvms_ee_planner ee;
    uvms_ee_state ee_state;
    int ee_stale; /* ee_d not yet computed for the current xi_d (model_refresh) */
} ModelCore;

#define MODEL_LAZY_OUTPUTS 1 /* ee_d: forward kinematics, computed when read */
#define MODEL_LAZY_VR(vr) ((vr) >= VR_ee_d_FIRST && (vr) < VR_ee_d_FIRST + N_ee_d)

#endif
