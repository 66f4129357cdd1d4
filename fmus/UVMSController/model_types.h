/*
 * model_types.h - UVMSController: the core structs the FMU keeps besides its variables.
 * ModelData (generated config.h) embeds uvms_ctrl_input, uvms_ctrl_output, uvms_gains and the
 * nominal uvms_params directly, so the variable table maps FMI names onto core fields.
 */
#ifndef UVMS_CONTROLLER_MODEL_TYPES_H
#define UVMS_CONTROLLER_MODEL_TYPES_H

#include "uvms_core.h"

typedef struct {
    uvms_ctrl ctrl;        /* built at ExitInitializationMode, constant afterwards */
    uvms_ctrl_state state; /* observer, integrators, adaptive gains */
} ModelCore;

#endif
