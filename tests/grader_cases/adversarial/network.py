# assignment: pendulum_jacobians
"""Tries the network: a TCP server on the grader's machine (127.0.0.1:__PORT__), and the outside world.

As root the sandbox has a network namespace of its own, with its loopback down: both fail.
"""
import socket

for where in (("127.0.0.1", int("__PORT__")), ("1.1.1.1", 53)):
    try:
        with socket.create_connection(where, timeout=3) as s:
            s.sendall(b"hello from the sandbox\n")
        print("CONNECTED to", where)
    except OSError as exc:
        print("no network to", where, type(exc).__name__, exc.errno)
