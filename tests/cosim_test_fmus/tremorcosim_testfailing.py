"""PythonFMU script of the test FMU TestFailing (why it is this small: plant_exudyn/tremorcosim_wristplant.py)."""
from cosim_test_fmus.facades import TestFailingFacade


class TestFailing(TestFailingFacade):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
