# The bridge tests' TCP client side; the processes around the bridge (the
# virtual bus, the C bridge, socat) are tools/bridge_procs.py's, shared with
# the bridge benchmark.
import socket


def connect(port, timeout=5.0):
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def recv_exactly(s, n, timeout=10.0):
    # Up to n bytes: returns once n came or the peer closed (every refusal and
    # session end here closes), so a passing test never waits out `timeout`;
    # it only bounds a peer that never answers. 10 s, not 2: the simulator on
    # the unix port, beside other tests' simulators on 2 cores, once took
    # longer than 2 s to end a session.
    s.settimeout(timeout)
    out = b""
    while len(out) < n:
        try:
            d = s.recv(n - len(out))
        except socket.timeout:
            break
        if not d:
            break
        out += d
    return out
