"""``python -m platoon_bridge --connect ENDPOINT (--run-id ID | --worker [--pool P]) [--gui]``.

With ``--run-id`` the bridge serves one run and exits. With ``--worker`` it is a worker of a pool
(default ``default``): it announces itself with a Zenoh liveliness token and serves runs one
after another as a coordinator (``platoon cosim``) hands them out, so Python, Zenoh and the SUMO
library load once, not once per run. Started by hand, for example on another machine through
a router, it waits for work until it is stopped; ``--once`` (what ``platoon cosim`` uses for the
workers it spawns) makes it exit when told there is no more work."""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m platoon_bridge", description=__doc__)
    p.add_argument("--connect", help="Zenoh endpoint of the controller, e.g. tcp/127.0.0.1:41234")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--run-id", help="namespace of the one run to serve: platoon/<run-id>/...")
    who.add_argument(
        "--worker", action="store_true", help="serve runs of a pool as a coordinator hands them out"
    )
    p.add_argument("--pool", default="default", help="the pool a worker serves (default: default)")
    p.add_argument("--worker-id", help="a worker's name in its pool (default: HOST-PID)")
    p.add_argument("--once", action="store_true", help="a worker exits when told there is no more work")
    p.add_argument(
        "--gui", action="store_true", help="run sumo-gui (through TraCI) instead of headless libsumo"
    )
    p.add_argument("--zenoh-config", help="a Zenoh configuration file (JSON5), e.g. to connect to a router")
    p.add_argument(
        "--low-latency",
        action="store_true",
        help="Zenoh's low-latency unicast transport, QoS off (both ends must agree)",
    )
    p.add_argument(
        "--timeout", type=float, default=10.0, help="seconds to wait for each message (default 10)"
    )
    args = p.parse_args(argv)
    if not args.connect and not args.zenoh_config:
        p.error("give --connect ENDPOINT or --zenoh-config FILE")
    from .link import serve, serve_worker  # zenoh and SUMO load only when needed

    if args.worker:
        import os
        import re
        import socket

        host = re.sub(r"[^A-Za-z0-9_.-]", "_", socket.gethostname())
        worker_id = args.worker_id or f"{host}-{os.getpid()}"
        if "/" in worker_id or "*" in worker_id or "/" in args.pool or "*" in args.pool:
            p.error("--worker-id and --pool cannot contain '/' or '*'")
        return serve_worker(
            connect=args.connect,
            pool=args.pool,
            worker_id=worker_id,
            once=args.once,
            gui=args.gui,
            timeout=args.timeout,
            config_file=args.zenoh_config,
            low_latency=args.low_latency,
        )
    return serve(
        connect=args.connect,
        run_id=args.run_id,
        gui=args.gui,
        timeout=args.timeout,
        config_file=args.zenoh_config,
        low_latency=args.low_latency,
    )


if __name__ == "__main__":
    raise SystemExit(main())
