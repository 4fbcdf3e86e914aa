# Power -100..100 to PWM duty and H-bridge direction, applied to every
# channel in one call so a multi-motor update is never half done.

def levels(powers):
    # (duty_u16, in1, in2) per motor; 0 coasts with both inputs low.
    out = []
    for p in powers:
        if p > 0:
            out.append((p * 65535 // 100, 1, 0))
        elif p < 0:
            out.append((-p * 65535 // 100, 0, 1))
        else:
            out.append((0, 0, 0))
    return out


class Motors:
    def __init__(self, bank):
        self._bank = bank  # hw motor bank: apply(levels), enable(on), deinit()
        self._active = False

    def apply(self, powers):
        active = any(powers)
        if active and not self._active:
            self._bank.enable(True)
        self._bank.apply(levels(powers))
        if not active and self._active:
            self._bank.enable(False)
        self._active = active

    def shutdown(self):
        self._bank.apply(levels([0] * self._bank.count))
        self._bank.enable(False)
        self._active = False
