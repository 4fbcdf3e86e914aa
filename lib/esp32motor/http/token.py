# The optional API token (setting api_token): the server loads this with the
# first request once a token is set. The client sends it as a Bearer header
# or one ?token=; either must be right.


def allowed(req, token):
    h = req.headers.get("Authorization")
    q = req.args.getlist("token") if "token" in req.args else ()
    return (h and h[:7].lower() == "bearer " and same(token, h[7:].strip())
            or len(q) == 1 and same(token, q[0]))


def same(expected, given):
    # Constant time in the length of `expected`: every byte is compared, a
    # wrong length too, with no early exit.
    a, b = expected.encode(), given.encode()  # the setting and the client's text
    n = len(b)
    diff = len(a) ^ n
    for i in range(len(a)):
        diff |= a[i] ^ (b[i] if i < n else 0)
    return diff == 0
