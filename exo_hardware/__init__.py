"""What a real wrist exoskeleton adds between the plant and the controller: its sensors
(joint encoders, an IMU gyroscope) and its actuators (motor, transmission, friction)."""
