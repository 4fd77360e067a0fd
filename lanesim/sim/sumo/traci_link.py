"""Starting a SUMO process and connecting TraCI to it, and closing it the way SUMO expects
(the TraCI backend of :class:`~lanesim.sim.sumo.simulation.Simulation`).

SUMO ends quietly only when it is sent TraCI's close command; a socket that just
goes away (an env never closed, a command cut short by Ctrl-C) makes it print
``Error: tcpip::Socket::recvAndCheck @ recv: peer shutdown`` and ``Quitting (on
error).``. So every connection this module opens is closed by :func:`close_quietly`:
the close command when the connection is in step, else SUMO is killed before the
socket closes; then the process is waited for, so no SUMO outlives its
connection. Connections still open when the interpreter exits are closed the
same way.
"""

from __future__ import annotations

import atexit
import os
import subprocess

#: How long SUMO may take to end after TraCI's close command before it is killed.
CLOSE_TIMEOUT_S = 10.0

#: Open connections: id(connection) → (connection, its SUMO process, the owning pid).
_open: dict[int, tuple[object, subprocess.Popen, int]] = {}
_exit_hook_registered = False


def connect_traci(cmd: list[str], label: str, timeout_s: float = 60.0):
    """Start a SUMO process and connect to it.

    traci.start polls the port once a second and prints each retry on stdout;
    polling briefly and quietly here makes a TraCI start ~1 s faster.
    """
    import time

    import traci
    from sumolib.miscutils import getFreeSocketPort

    global _exit_hook_registered
    if not _exit_hook_registered:  # at the first connection, not at import
        atexit.register(close_all)
        _exit_hook_registered = True
    port = getFreeSocketPort()
    process = subprocess.Popen([*cmd, "--remote-port", str(port)],
                               stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            connection = traci.connect(port, numRetries=0, proc=process, label=label)
        except traci.TraCIException:  # SUMO exited (bad input): its message is on stderr
            raise
        except traci.FatalTraCIError:
            if process.poll() is not None:
                raise traci.TraCIException("SUMO exited before TraCI could connect") from None
            if time.monotonic() > deadline:
                process.kill()
                process.wait()
                raise
            time.sleep(0.02)
            continue
        _open[id(connection)] = (connection, process, os.getpid())
        _track_commands(connection)
        # SUMO takes the connection before it has read its inputs; one that then fails
        # (a state it refuses) would show only at the next command: ask now, so a
        # start fails where it should.
        try:
            connection.getVersion()
        except Exception:
            close_quietly(connection)
            raise
        return connection


def _track_commands(connection) -> None:
    """Mark a connection whose command was cut short (Ctrl-C, an exception raised by a
    signal handler) while SUMO's reply was still unread: it is out of step, and any
    command sent on it would read that stale reply. (traci 1.28 sends every command
    through ``Connection._sendExact``; SUMO and traci are pinned to one version.)"""
    import traci

    send = connection._sendExact

    def tracked():
        connection.lanesim_out_of_step = True
        try:
            result = send()
        except traci.TraCIException:  # SUMO's error reply, read in full: still in step
            connection.lanesim_out_of_step = False
            raise
        connection.lanesim_out_of_step = False
        return result

    connection.lanesim_out_of_step = False
    connection._sendExact = tracked


def close_quietly(api) -> None:
    """Close libsumo or a TraCI connection; one already closed, or gone, is left alone.

    A TraCI connection gets the close command, and its SUMO is waited for. One whose
    last command was cut short (out of step), or whose close command fails, has its
    SUMO killed first, so that SUMO has no broken socket to report.
    """
    entry = _open.get(id(api))
    if entry is None:
        if hasattr(api, "getLabel"):  # a TraCI connection closed before
            return
        try:
            api.close()  # libsumo
        except Exception:  # already gone (SUMO ended or crashed): nothing left to close
            pass
        return
    connection, process, owner_pid = entry
    if owner_pid != os.getpid():
        # A forked copy of the process that opened it: closing would end the parent's SUMO.
        return
    del _open[id(api)]
    try:
        if getattr(connection, "lanesim_out_of_step", False):
            # A command was cut short: SUMO is still busy with it or has answered it. A
            # close command now would read that answer, and SUMO would report the
            # socket it then loses: it is killed before anything more is sent.
            raise ConnectionAbortedError("a TraCI command was cut short")
        connection.close(wait=False)  # TraCI's close command; SUMO answers and ends
    except Exception:
        if process.poll() is None:
            process.kill()
        # traci 1.28 leaves the socket open when the command fails; closing it now (SUMO
        # is gone) lets close() finish its bookkeeping without sending anything.
        sock, connection._socket = connection._socket, None
        if sock is not None:
            sock.close()
        try:
            connection.close(wait=False)
        except Exception:
            pass
    try:
        process.wait(timeout=CLOSE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def close_all() -> None:
    """Close every TraCI connection this process opened (run at interpreter exit)."""
    for connection, _, owner_pid in list(_open.values()):
        if owner_pid == os.getpid():
            close_quietly(connection)
