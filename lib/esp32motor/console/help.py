# The console's `help`, loaded with the first `help` typed: the usages and
# texts of the verb table (table.py), every verb or one.
from ..errors import CommandError


def run(app, args):
    # help: every verb; help <name>: that one (help st: each st verb).
    from . import table  # loaded already: it runs this

    one = args[0] if args else None
    if one and table.entry(one) is None:
        raise CommandError("unknown command '%s'" % one)
    out = [] if one else ["commands:"]
    for e in table.VERBS:
        text = e[table.HELP]
        if text is None:
            continue
        u = table.usage(e)
        if not one:
            out.append("  %-38s %s" % (u, text))
        elif e[table.NAME] == one:
            out.append("%s  %s" % (u, text))
        elif e[table.NAME].split()[0] == one:
            out.append("%-38s %s" % (u, text))
    return out
