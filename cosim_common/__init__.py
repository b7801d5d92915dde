"""Pieces shared by every tremor-cosim component: strict settings and the FMI plumbing.

``settings`` is pure Python (used by the component cores); ``fmi_facade`` is the thin
PythonFMU base class every FMU script derives from; ``fmu_build`` packages a facade into a
standard-compliant FMU. Only ``settings`` is imported here, so cores stay free of FMI imports.
"""
from cosim_common.settings import ProblemList, SettingsError, setting

__all__ = ["ProblemList", "SettingsError", "setting"]
