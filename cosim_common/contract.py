"""Names every FMU of the loop shares (../shared/design/signals.md): axis order, the state,
the preview length. One definition, so a component cannot drift from the contract."""

AXES = ("rud", "fe")  # RUD first, then FE, everywhere
AXIS_WORDS = {"rud": "about RUD (+ radial)", "fe": "about FE (+ extension)"}
STATE_NAMES = ("q_rud", "q_fe", "dq_rud", "dq_fe")  # the plant's outputs, the controller's inputs
PREVIEW_STEPS = 20  # N: previews name[k], k = 1..N, mean t + k h
# how a tremor torque sample is held over a step [t, t + h): "zero" (its start value) or
# "first" (ramped to the next sample); the plant integrates it so, the controller must assume the same
TREMOR_HOLDS = ("zero", "first")
