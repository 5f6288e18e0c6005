"""``teleadapt play [--scenario NAME_OR_FILE] [--host 127.0.0.1] [--port 8000]``: the browser playground."""

from __future__ import annotations

import sys
import time

__all__ = ["add_parser", "check_pace"]


def add_parser(subparsers) -> None:
    """Register the ``play`` sub-command on an ``argparse`` subparsers object."""
    p = subparsers.add_parser(
        "play",
        help="a browser playground: drag the master with the mouse, watch the slave follow and adapt",
        description="Start a local web server and print its address.  The page's mouse is the operator's hand; "
        "the teleoperator runs on the server at its control rate (1 kHz) in real time with the compiled engine.",
    )
    p.add_argument(
        "--scenario",
        default=None,
        metavar="NAME_OR_FILE",
        help="a built-in scenario or a TOML file (default: the playground's two arms and a wall)",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8000, help="TCP port (default 8000; 0: any free port)")
    p.add_argument("--max-sessions", type=int, default=4, help="tabs served at once (default 4)")
    p.set_defaults(func=_play)


def check_pace(make_session, samples: int = 2000) -> tuple[float, float]:
    """Compile and time a throwaway session: ``(microseconds per sample, dt [s])``."""
    s = make_session()
    s.advance(10)  # compiles (or loads the cache)
    t0 = time.perf_counter()
    s.advance(samples)
    return (time.perf_counter() - t0) / samples * 1e6, s.dt


def _play(args) -> int:
    try:
        import uvicorn

        from .server import create_app
    except ImportError as exc:
        print(f"teleadapt play needs the play extra: pip install 'teleadapt[play]' ({exc})", file=sys.stderr)
        return 2
    from ..scenarios.schema import ScenarioError
    from .session import LiveSession, PlayError, load_play_scenario

    if not 0 <= args.port <= 65535:
        print(f"teleadapt play: --port must be in [0, 65535], got {args.port}", file=sys.stderr)
        return 2
    if args.max_sessions < 1:
        print(f"teleadapt play: --max-sessions must be >= 1, got {args.max_sessions}", file=sys.stderr)
        return 2
    try:
        sc = load_play_scenario(args.scenario)
        us, dt = check_pace(lambda: LiveSession(sc))
    except (ScenarioError, PlayError, ValueError) as exc:
        print(f"teleadapt play: {exc}", file=sys.stderr)
        return 2
    verdict = "keeps pace" if us * 1e-6 < 0.5 * dt else "CANNOT keep pace"
    print(f"teleadapt play: {sc.name}, {us:.1f} us of compute per {dt * 1e3:g} ms sample: {verdict}", flush=True)
    app = create_app(lambda: LiveSession(sc), max_sessions=args.max_sessions)
    config = uvicorn.Config(app, host=args.host, port=args.port, log_level="warning", ws="websockets-sansio")
    server = uvicorn.Server(config)
    _announce(server, args.host)
    try:
        server.run()
    except KeyboardInterrupt:  # uvicorn shuts down on Ctrl-C, then raises the signal again for its caller
        pass
    except SystemExit:  # uvicorn exits when it cannot start (its own line says why)
        pass
    if not server.started:
        print(
            f"teleadapt play: could not listen on {args.host}:{args.port} (in use? --port 0 picks a free one)",
            file=sys.stderr,
        )
        return 2
    print("teleadapt play: stopped", flush=True)
    return 0


def _announce(server, host: str) -> None:
    """Print the address once the socket is bound (the port may have been 0: any free port)."""
    startup = server.startup

    async def announced(sockets=None):
        await startup(sockets=sockets)
        for s in server.servers:
            for sock in s.sockets:
                port = sock.getsockname()[1]
                shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
                print(f"teleadapt play: open http://{shown}:{port}/ (Ctrl-C stops)", flush=True)
                return

    server.startup = announced
