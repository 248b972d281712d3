"""`lfd-daemon robot disarm | arm | status`: the operator's stop, from any terminal.

Disarmed, the sim stops at its braking limit, holds the pose and drops every target, from
any daemon, until it is armed again; a reset leaves it disarmed. Armed, it takes no target
until the targets pause for the deadman time: releasing a stop never restarts a motion by
itself. `status` reads one state.
"""

from __future__ import annotations

import argparse

VERBS = ("disarm", "arm", "status")
STATE_TIMEOUT_S = 2.0  # the sim publishes 250 states a second


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot", help="disarm (stop) or arm the robot, or show its state",
                       description=__doc__)
    p.add_argument("verb", choices=VERBS, metavar="{disarm,arm,status}")
    p.add_argument("--robot", metavar="NAME", help="robot name in the Zenoh keys")
    p.add_argument("--config", help="TOML file merged over configs/default.toml")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.config import load_config
    from lfd_daemon.errors import DeviceError
    from lfd_daemon.transport.keys import Keys
    from lfd_daemon.transport.link import RobotLink, wait_alive
    from lfd_daemon.transport.session import open_session, session_config

    zc = load_config(args.config).zenoh.for_robot(args.robot)
    keys = Keys(zc.prefix, zc.robot)
    with open_session(session_config(zc, "node")) as z, RobotLink(z, keys) as link:
        if not wait_alive(z, keys, "sim", STATE_TIMEOUT_S):  # connecting takes a moment
            raise DeviceError(f"no sim for robot {keys.robot} within {STATE_TIMEOUT_S:g} s "
                              "(is the sim running?)")
        if args.verb == "status":
            s, _ = link.wait_for(lambda _s: True, STATE_TIMEOUT_S)
            state = "disarmed" if s.disarmed else "armed"
            if not s.disarmed and _sim_health(z, keys, min(5.0, 1.5 / zc.health_hz)).get(
                    "waiting_for_pause"):
                state += " (waiting for the targets to pause)"
            print(f"robot {keys.robot}: {state}, t {s.t:.1f} s, "
                  f"TCP {[round(float(v), 3) for v in s.ee_position]} m, gripper "
                  f"{1e3 * s.gripper_width:.0f} mm, stream {s.stream} (accepted {s.accepted}, "
                  f"rejected {s.rejected}, dropped {s.dropped})")
            return 0
        reply = link.command(args.verb, {})
    if reply.get("armed"):
        print(f"robot {keys.robot}: armed; it follows the next stream of targets once the "
              "targets pause (a teleop hand out of view and back, or a new daemon)")
    else:
        print(f"robot {keys.robot}: disarmed; it holds its pose and drops every target until "
              "`lfd-daemon robot arm`")
    return 0


def _sim_health(z, keys, timeout_s: float) -> dict:
    """The sim's next health message, or {} if none comes in time. Whether the sim waits
    for the targets to pause after `arm` is told there, not in a state."""
    import json
    import queue

    got: queue.Queue[bytes] = queue.Queue()
    sub = z.declare_subscriber(keys.health("sim"), lambda s: got.put(s.payload.to_bytes()))
    try:
        health = json.loads(got.get(timeout=timeout_s))
    except (queue.Empty, ValueError):
        return {}
    finally:
        sub.undeclare()
    return health if isinstance(health, dict) else {}
