# The REST API and the WebSocket /ws on microdot. Parts, each loaded on first use:
#   server.py     the server and the routes every front end uses (at boot, by serve)
#   st.py         /st...: the ST3215 bus servo routes (the first /st request)
#   setup.py      /, /ui, /config, /settings, /radio/ble (the first of them); ui.html is its page
#   ota.py        /ota...: updates over WiFi (the first)
#   errors.py     the JSON answers to refused requests (the first refusal)
#   token.py      the API token check (the first request once a token is set)
#   ws.py         the WebSocket /ws, framed by ws_frames.py (the first client)
def create_app(app):
    from .server import Server

    return Server(app)


def serve(app):
    from .server import serve

    return serve(app)
