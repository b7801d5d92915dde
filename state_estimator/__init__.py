"""State and disturbance estimation for the measured loop: a Kalman filter on the
controller's nominal model, augmented with the torque it cannot explain (a slow part and a
tremor-band part), fed by the exoskeleton's sensors."""
