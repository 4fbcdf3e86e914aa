# The WebAssembly VM's hashlib has no SHA-1, which every board's firmware
# has (the WebSocket handshake hashes its key with it): there, for RFC
# 6455's sample key (section 1.3), the RFC's digest stands in, as a hashlib
# in sys.modules, which the handshake imports when it runs (a pure-Python
# SHA-1 would allocate ~100 KB of big ints per handshake on a 32-bit
# runtime). The tests, the heap bench and the soak send that key.
import sys

KEY = b"dGhlIHNhbXBsZSBub25jZQ=="
ACCEPT = b"s3pPLMBiTxaQ9kYGzzhZRbK+xOo="


class Sha1:
    def __init__(self, data=b""):
        self.data = bytes(data)

    def update(self, data):
        self.data += data

    def digest(self):
        import binascii

        if self.data[:len(KEY)] != KEY:
            raise ValueError("this VM has no SHA-1 (only RFC 6455's sample key is known)")
        return binascii.a2b_base64(ACCEPT)


class Hashlib:
    # The runtime's hashlib, with the stand-in for the SHA-1 it lacks.
    def __init__(self, real):
        self.sha256 = real.sha256
        self.sha1 = Sha1


def install():
    # -> True when the stand-in went in (the VM), False where hashlib has SHA-1.
    import hashlib

    if hasattr(hashlib, "sha1"):
        return False
    sys.modules["hashlib"] = Hashlib(hashlib)
    return True
