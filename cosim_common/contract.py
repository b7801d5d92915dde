"""The signal contract every FMU of the loop shares (``docs/signals.md``): axis order, the
state, the preview length, the communication step, how a tremor sample is held over a step
and the tremor sensor's default delay. One definition, so a component cannot drift from the
contract."""

AXES = ("rud", "fe")  # RUD first, then FE, everywhere
AXIS_WORDS = {"rud": "about RUD (+ radial)", "fe": "about FE (+ extension)"}
STATE_NAMES = ("q_rud", "q_fe", "dq_rud", "dq_fe")  # the plant's outputs, the controller's inputs
PREVIEW_STEPS = 20  # N: previews name[k], k = 1..N, mean t + k h
SAMPLE_TIME = 0.005  # s: the communication step h, 200 Hz
# How a tremor torque sample is held over a step [t, t + h): its start value (zero-order
# hold) or ramped to the next sample (first-order hold). The plant integrates it so; a
# controller fed a forecast must assume the same.
ZERO_ORDER, FIRST_ORDER = "zero_order", "first_order"
TREMOR_HOLDS = (ZERO_ORDER, FIRST_ORDER)
# The tremor sensor's age (s) at the predictor's input: the TremorSource delivers its
# observed torque this late, and the predictor's forecasts count from it.
TREMOR_DELAY = 0.005
