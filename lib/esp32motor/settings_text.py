# The settings as the settings commands see them: parsed from text, each
# rule as a message, secrets masked. Loaded on first use (settings.py).
from .errors import CommandError
from .parse import parse_int
from .settings import SCHEMA, valid

SECRETS = ("wifi_password", "api_token")
_MASK = "********"


def describe(name):
    # The client-facing rule for a setting, used as its error message.
    default, kind, arg = SCHEMA[name]
    if kind == "bytes":
        return "%s must be at most %d bytes" % (name, arg)
    if kind == "choice":
        return "%s must be one of: %s" % (name, ", ".join(a for a in arg if a))
    if kind == "int":
        return "%s must be between 0 and %d" % (name, arg)
    if kind == "bool":
        return "%s must be 0 or 1" % name
    if kind == "hostname":
        return "%s must be 1-%d characters of a-z, 0-9 and '-'" % (name, arg)
    return "%s has an invalid value" % name


def reject(name):
    # Raises the CommandError for an invalid value of `name`.
    if name not in SCHEMA:
        raise CommandError("Unknown setting '%s'" % name)
    raise CommandError(describe(name))


def from_text(name, text):
    # Console and HTTP give text; turn it into the setting's type, then check.
    if name not in SCHEMA:
        reject(name)
    kind = SCHEMA[name][1]
    value = text
    if kind == "int":
        value = parse_int(text, "u32")
    elif kind == "bool":
        value = True if text in ("1", "true", "on") else False if text in ("0", "false", "off") else None
    elif kind == "dict":
        raise CommandError("%s is set by the build or deploy tool" % name)
    if not valid(name, value):
        reject(name)
    return value


def public(settings):
    # Every setting, secrets masked when set.
    out = {}
    for name in SCHEMA:
        v = settings.get(name)
        if name in SECRETS and v:
            v = _MASK
        out[name] = v
    return out
