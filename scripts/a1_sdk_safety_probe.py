"""Measure unitree_legged_sdk's ``Safety::PowerProtect`` from its prebuilt library, each trial in a subprocess
(the function ends the process with ``exit`` when it trips).

    python scripts/a1_sdk_safety_probe.py SDK_DIR/lib/libunitree_legged_sdk_amd64.so

The library is loaded with ctypes (no build, nothing sent on any network); ``LowCmd`` and ``LowState`` are
comm.h's packed structs (v3.3.1). For each factor it finds, by bisection on the motors' power
``sum |tauEst dq|`` [W], the smallest power that ends the process within 50 calls, and how many calls at
twice that power it takes; for ``PositionProtect`` (its default limit, 0.087 rad), the FR calf's angle
below its upper end (-0.916 rad in the library) from which it ends the process; it prints one JSON object.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import subprocess
import sys

LOW_CMD_SIZE = 730
"""sizeof(LowCmd), packed (v3.3.1 comm.h)."""
LOW_STATE_SIZE = 891
"""sizeof(LowState), packed."""
MOTOR_STATE = 63
"""Offset of ``motorState[0]`` in ``LowState``: 10 bytes of header, the 53-byte ``IMU``."""
MOTOR_STATE_SIZE = 38
DQ, TAU_EST = 5, 13
"""Offsets of ``dq`` and ``tauEst`` in ``MotorState``."""
SAFETY_CTOR = "_ZN18UNITREE_LEGGED_SDK6SafetyC1ENS_10LeggedTypeE"
POWER_PROTECT = "_ZN18UNITREE_LEGGED_SDK6Safety12PowerProtectERNS_6LowCmdERNS_8LowStateEi"
POSITION_PROTECT = "_ZN18UNITREE_LEGGED_SDK6Safety15PositionProtectERNS_6LowCmdERNS_8LowStateEd"
Q = 1
"""Offset of ``q`` in ``MotorState``."""
STAND = [0.0, 0.8, -1.5] * 4
"""A pose well inside the ranges [rad]."""
A1 = 1
"""``LeggedType::A1`` (quadruped.h: Aliengo, A1)."""
CALLS = 50


def load(library: str) -> tuple[ctypes.CDLL, ctypes.Array, ctypes.Array, ctypes.Array]:
    """The library, a ``Safety(LeggedType::A1)`` and a zeroed ``LowCmd`` and ``LowState``."""
    ctypes.CDLL(ctypes.util.find_library("lcm") or "liblcm.so", mode=ctypes.RTLD_GLOBAL)  # the SDK's -llcm
    lib = ctypes.CDLL(library)
    safety = ctypes.create_string_buffer(64)
    getattr(lib, SAFETY_CTOR)(safety, ctypes.c_int(A1))
    return lib, safety, ctypes.create_string_buffer(LOW_CMD_SIZE), ctypes.create_string_buffer(LOW_STATE_SIZE)


def position_trial(library: str, calf_rad: float) -> int:
    """In this process: call PositionProtect ``CALLS`` times with the FR calf at ``calf_rad``."""
    lib, safety, cmd, state = load(library)
    for k, q in enumerate([*STAND[:2], calf_rad, *STAND[3:]]):
        ctypes.c_float.from_buffer(state, MOTOR_STATE + k * MOTOR_STATE_SIZE + Q).value = q
    protect = getattr(lib, POSITION_PROTECT)
    protect.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double]
    for call in range(1, CALLS + 1):
        print(call, flush=True)
        protect(ctypes.addressof(safety), ctypes.addressof(cmd), ctypes.addressof(state), 0.087)
    return CALLS


def trial(library: str, factor: int, power_W: float) -> int:
    """In this process: call PowerProtect ``CALLS`` times at ``power_W``; print and return the calls made."""
    lib, safety, cmd, state = load(library)
    per_motor = power_W / 12.0
    for k in range(12):
        base = MOTOR_STATE + k * MOTOR_STATE_SIZE
        ctypes.c_float.from_buffer(state, base + DQ).value = 10.0  # [rad/s]
        ctypes.c_float.from_buffer(state, base + TAU_EST).value = per_motor / 10.0  # [N m]
    protect = getattr(lib, POWER_PROTECT)
    for call in range(1, CALLS + 1):
        print(call, flush=True)
        protect(safety, cmd, state, ctypes.c_int(factor))
    return CALLS


def calls_until_exit(library: str, *args: object) -> tuple[int | None, int]:
    """(calls after which the process ended, or None; its exit status) of one trial in a subprocess:
    ``args`` are a power trial's factor and power [W], or ``"position"`` and the calf's angle [rad]."""
    result = subprocess.run(
        [sys.executable, __file__, "--trial", library, *map(repr, args)],
        capture_output=True,
        text=True,
        check=False,
    )
    calls = [int(line) for line in result.stdout.splitlines() if line.isdigit()]
    if not calls:
        raise SystemExit(f"the trial failed before its first call: {result.stderr.strip()[-300:]}")
    return (calls[-1] if result.returncode != 0 else None), result.returncode


def measure(library: str) -> dict[str, object]:
    out: dict[str, object] = {"library": library, "calls_per_trial": CALLS, "factors": {}}
    for factor in (1, 5, 9, 10):
        low, high = 0.0, 4000.0
        for _ in range(30):
            mid = 0.5 * (low + high)
            if calls_until_exit(library, factor, mid)[0] is None:
                low = mid
            else:
                high = mid
        calls, status = calls_until_exit(library, factor, 2.0 * high)
        out["factors"][str(factor)] = {
            "limit_W": round(high, 3),
            "calls_to_exit_at_twice_the_limit": calls,
            "exit_status": status,
        }
    low, high = -1.5, -0.916  # the calf's angle: no trip, trip
    for _ in range(30):
        mid = 0.5 * (low + high)
        if calls_until_exit(library, "position", mid)[0] is None:
            low = mid
        else:
            high = mid
    calls, status = calls_until_exit(library, "position", high)
    out["position_protect"] = {
        "limit_rad": 0.087,
        "fr_calf_trips_from_rad": round(high, 5),
        "calls_to_exit": calls,
        "exit_status": status,
    }
    return out


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--trial" and sys.argv[3] == "'position'":
        position_trial(sys.argv[2], float(sys.argv[4]))
    elif len(sys.argv) == 5 and sys.argv[1] == "--trial":
        trial(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
    elif len(sys.argv) == 2:
        print(json.dumps(measure(sys.argv[1])))
    else:
        print("usage: python scripts/a1_sdk_safety_probe.py LIBRARY.so", file=sys.stderr)
        raise SystemExit(2)
