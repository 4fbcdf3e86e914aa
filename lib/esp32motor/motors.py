# Power -100..100 to PWM duty and H-bridge direction, applied to every
# channel in one call so a multi-motor update is never half done.


class Motors:
    def __init__(self, bank):
        self._bank = bank  # hw motor bank: apply(levels), enable(on), deinit()
        self._active = False

    def apply(self, powers):
        # (duty_u16, in1, in2) per motor; 0 coasts with both inputs low.
        bank = self._bank
        active = any(powers)
        if active and not self._active:
            bank.enable(True)
        out = []
        for p in powers:
            out.append((p * 65535 // 100, 1, 0) if p > 0 else (-p * 65535 // 100, 0, 1) if p else (0, 0, 0))
        bank.apply(out)
        if not active and self._active:
            bank.enable(False)
        self._active = active

    def shutdown(self):
        self._bank.apply([(0, 0, 0)] * self._bank.count)
        self._bank.enable(False)
        self._active = False
