"""The A1's low-level datagrams (:mod:`legged_thermal.deploy.wire`) against golden ones of unitree_legged_sdk
v3.3.1's library (``tests/fixtures/a1_sdk_v3.3.1_datagrams.json``: commands it sent, a state it accepted,
and what it read from that state), and the CRC."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from legged_thermal.deploy.wire import COMMAND_LENGTH, STATE_LENGTH, WireCommand, WireState, crc_ok

FIXTURE = json.loads((Path(__file__).parent / "fixtures" / "a1_sdk_v3.3.1_datagrams.json").read_text())


def command_of(motors: dict[str, list[float]]) -> WireCommand:
    command = WireCommand()
    command.mode[:12] = 0x0A
    for name in ("q", "dq", "tau", "kp", "kd"):
        getattr(command, name)[:12] = motors[name]
    return command


@pytest.mark.parametrize("golden", FIXTURE["commands"], ids=lambda c: c["name"])
def test_command_codec_reproduces_the_librarys_datagrams(golden: dict) -> None:
    datagram = bytes.fromhex(golden["datagram"])
    assert len(datagram) == COMMAND_LENGTH and crc_ok(datagram)
    assert command_of(golden["motors"]).encode() == datagram  # byte for byte, CRC included
    decoded = WireCommand.decode(datagram)
    np.testing.assert_allclose(decoded.q[:12], golden["motors"]["q"], atol=1e-6)
    assert decoded.level_flag == 0xFF and (decoded.mode[:12] == 0x0A).all() and (decoded.kp[12:] == 0).all()
    if golden["name"] == "walking":
        assert (decoded.kp[:12] == 20.0).all() and (decoded.kd[:12] == 0.5).all()
    else:  # what a real robot would get: negative gains and torque
        assert (decoded.kp[:12] == -48.0).all() and (decoded.kd[:12] == -1096.0).all()
        assert (decoded.tau[:12] == -12.0).all()


def test_state_codec_matches_what_the_library_read() -> None:
    datagram = bytes.fromhex(FIXTURE["state"]["datagram"])
    library = FIXTURE["state"]["library_decoded"]
    assert len(datagram) == STATE_LENGTH and crc_ok(datagram)
    state = WireState.decode(datagram)
    np.testing.assert_allclose(state.quaternion_wxyz, library["quaternion"], rtol=1e-7)
    np.testing.assert_allclose(state.gyroscope, library["gyroscope"], rtol=1e-7)
    np.testing.assert_allclose(state.q, library["q"], rtol=1e-7)
    np.testing.assert_allclose(state.dq, library["dq"], rtol=1e-7)
    np.testing.assert_array_equal(state.tau_est, library["tauEst"])
    np.testing.assert_array_equal(state.temperature, library["temperature"])
    np.testing.assert_array_equal(state.foot_force, library["footForce"])
    assert state.tick == library["tick"] and state.level_flag == library["levelFlag"]
    assert state.encode() == datagram


def test_a_flipped_bit_fails_the_crc() -> None:
    for golden in (FIXTURE["commands"][0]["datagram"], FIXTURE["state"]["datagram"]):
        datagram = bytearray.fromhex(golden)
        datagram[40] ^= 0x04
        assert not crc_ok(bytes(datagram))
    with pytest.raises(ValueError, match="CRC False"):
        WireCommand.decode(bytes(bytearray.fromhex(FIXTURE["commands"][0]["datagram"])[:-1] + b"\x00"))
    with pytest.raises(ValueError, match="609 bytes"):
        WireCommand.decode(bytes.fromhex(FIXTURE["commands"][0]["datagram"])[:-1])
