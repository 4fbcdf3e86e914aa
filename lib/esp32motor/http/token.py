# The optional API token (setting api_token): the server loads this with the
# first request once a token is set. The client sends it as a Bearer header
# or one ?token=; either must be right.
from ..clients import same


def allowed(req, token):
    h = req.headers.get("Authorization")
    q = req.args.getlist("token") if "token" in req.args else ()
    return (h and h[:7].lower() == "bearer " and same(token, h[7:].strip())
            or len(q) == 1 and same(token, q[0]))
