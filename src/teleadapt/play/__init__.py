"""``teleadapt play``: a browser playground where the mouse is the operator's hand.

:mod:`~teleadapt.play.session` runs one live teleoperator in the compiled engine, :mod:`~teleadapt.play.server`
serves the page (``static/``) and one session per tab over a WebSocket, :mod:`~teleadapt.play.cli` is the
command.  Needs the ``play`` extra (Starlette, uvicorn, websockets).
"""
