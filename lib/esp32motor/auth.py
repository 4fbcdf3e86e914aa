# The optional API token (setting api_token; empty = no token, as the API
# reference has it). Front ends pass what the client sent; the comparison
# takes the same time whatever the client guessed.

# /health for monitors; the controller page (static, no data) so it can ask for the token.
OPEN_PATHS = ("/health", "/ui")
UNAUTHORIZED = "Missing or wrong API token (send Authorization: Bearer <token> or ?token=<token>)"


def same(expected, given):
    # Constant time in the length of `expected`: every byte is compared,
    # a wrong length too, with no early exit.
    a = expected.encode() if isinstance(expected, str) else bytes(expected)
    b = given.encode() if isinstance(given, str) else bytes(given)
    n = len(b)
    diff = len(a) ^ n
    for i in range(len(a)):
        diff |= a[i] ^ (b[i] if i < n else 0)
    return diff == 0


def allowed(token, path, header=None, query=None):
    # token: the stored setting; header: Authorization ("Bearer <token>");
    # query: the list of ?token= values. Both may carry it; either must be right.
    if not token or path in OPEN_PATHS:
        return True
    if header and header[:7].lower() == "bearer " and same(token, header[7:].strip()):
        return True
    return query is not None and len(query) == 1 and same(token, query[0])
