"""``python -m platoon_bridge --connect ENDPOINT (--run-id ID | --worker ID) [--gui]``.

With ``--run-id`` the bridge serves one run and exits. With ``--worker`` it serves runs one
after another, as the controller hands them out, and exits when told there are no more: Python,
Zenoh and the SUMO library load once, not once per run."""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m platoon_bridge", description=__doc__)
    p.add_argument("--connect", help="Zenoh endpoint of the controller, e.g. tcp/127.0.0.1:41234")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--run-id", help="namespace of the one run to serve: platoon/<run-id>/...")
    who.add_argument("--worker", metavar="ID", help="serve runs as handed out on platoon/<ID>/next")
    p.add_argument("--gui", action="store_true", help="run sumo-gui (through TraCI) instead of headless libsumo")
    p.add_argument("--zenoh-config", help="a Zenoh configuration file (JSON5), e.g. to connect to a router")
    p.add_argument("--low-latency", action="store_true",
                   help="Zenoh's low-latency unicast transport, QoS off (both ends must agree)")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for each message (default 10)")
    args = p.parse_args(argv)
    if not args.connect and not args.zenoh_config:
        p.error("give --connect ENDPOINT or --zenoh-config FILE")
    from .link import serve, serve_worker  # zenoh and SUMO load only when needed

    if args.worker:
        return serve_worker(connect=args.connect, worker_id=args.worker, gui=args.gui, timeout=args.timeout,
                            config_file=args.zenoh_config, low_latency=args.low_latency)
    return serve(connect=args.connect, run_id=args.run_id, gui=args.gui, timeout=args.timeout,
                 config_file=args.zenoh_config, low_latency=args.low_latency)


if __name__ == "__main__":
    raise SystemExit(main())
