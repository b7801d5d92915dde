"""PythonFMU script of the test FMU TestPdController (why it is this small: plant_exudyn/tremorcosim_wristplant.py)."""
from cosim_test_fmus.facades import TestPdControllerFacade


class TestPdController(TestPdControllerFacade):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
