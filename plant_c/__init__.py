"""The forearm-wrist plant as a C source FMU (WristPlantC.fmu), built by ``tremorsim build``
where a C compiler exists (``plant_c.build``)."""
