"""PythonFMU script of the test FMU TestGain (why it is this small: plant_exudyn/tremorcosim_wristplant.py)."""
from cosim_test_fmus.facades import TestGainFacade


class TestGain(TestGainFacade):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
