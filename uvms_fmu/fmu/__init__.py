"""Native FMUs: one variable table per FMU drives everything else.

    variables.py  the tables (UVMSController, UVMSPlant, UVMSPlanner): names, causality, units,
                  start values, value references and the C field each variable lives in
    generate.py   table -> modelDescription.xml (FMI 2.0 / 3.0), buildDescription.xml, the C
                  config.h / model_vars.c of each FMU, the Python names, a Markdown table
    build.py      generate + compile (gcc) + zip the .fmu files (`uvms build`)
    ssp.py        the closed loop (planner, controller, plant; FMI 2) as an SSP file (`uvms ssp`)
    container.py  the closed loop as one FMU: fmpy's container FMU holding the three FMUs

Generated files are build products (build/fmus/, git-ignored); nothing generated is committed.
"""
