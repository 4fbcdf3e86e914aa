# PWM hobby servo: angle 0..180 to a 500..2500 us pulse at 50 Hz.


class Servo:
    def __init__(self, output, min_us=500, max_us=2500):
        self._out = output  # hw servo output: pulse_us(us), 0 releases
        self.min_us = min_us
        self.max_us = max_us

    def set_angle(self, angle):
        self._out.pulse_us(self.min_us + (self.max_us - self.min_us) * angle // 180)

    def release(self):
        self._out.pulse_us(0)
