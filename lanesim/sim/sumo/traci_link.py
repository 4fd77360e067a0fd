"""Starting a SUMO process and connecting TraCI to it, and closing a connection that may
already be gone (the TraCI backend of :class:`~lanesim.sim.sumo.simulation.Simulation`)."""

from __future__ import annotations


def connect_traci(cmd: list[str], label: str, timeout_s: float = 60.0):
    """Start a SUMO process and connect to it.

    traci.start polls the port once a second and prints each retry on stdout;
    polling briefly and quietly here makes a TraCI start ~1 s faster.
    """
    import subprocess
    import time

    import traci
    from sumolib.miscutils import getFreeSocketPort

    port = getFreeSocketPort()
    process = subprocess.Popen([*cmd, "--remote-port", str(port)],
                               stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return traci.connect(port, numRetries=0, proc=process, label=label)
        except traci.TraCIException:  # SUMO exited (bad input): its message is on stderr
            raise
        except traci.FatalTraCIError:
            if process.poll() is not None:
                raise traci.TraCIException("SUMO exited before TraCI could connect") from None
            if time.monotonic() > deadline:
                process.kill()
                raise
            time.sleep(0.02)


def close_quietly(api) -> None:
    try:
        api.close()
    except Exception:  # already gone (SUMO ended or crashed): nothing left to close
        pass
