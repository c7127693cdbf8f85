"""The GRBL turntable driver against the GRBL emulator, through the real serial stack:
moves in degrees, wrap-around, limits, an alarm mid-move, abort by jog-cancel."""

from __future__ import annotations

import random
import threading
from collections.abc import Iterator

import pytest
from tests.devices.grbl_emulator import Faults, GrblEmulator
from tests.devices.test_grbl import FAST, wait_for

from stripescan.devices import DeviceError
from stripescan.devices.grbl_rotary import GrblTurntable, rotary_target, wrap_deg

FEED_DEG_MIN = 36_000.0  # 600 deg/s: a quarter turn takes 0.15 s


@pytest.fixture
def emulator() -> Iterator[GrblEmulator]:
    """A 4-axis GRBL (A after X, Y, Z) with soft limits off: the table turns without end."""
    with GrblEmulator(axes="XYZA", soft_limits=False) as emu:
        yield emu


def connect(emu: GrblEmulator, **kw: object) -> GrblTurntable:
    options: dict[str, object] = {"feed_deg_min": FEED_DEG_MIN, "timeouts": FAST}
    options.update(kw)
    return GrblTurntable(emu.port, **options)  # type: ignore[arg-type]


def jogs(emu: GrblEmulator) -> list[str]:
    return [line for line in emu.lines if line.startswith("$J=")]


def test_moves_in_degrees_on_the_a_axis(emulator: GrblEmulator) -> None:
    with connect(emulator) as table:
        assert table.angle_deg == 0.0 and table.version == "1.1h"
        assert table.rotate_to(90.0) == pytest.approx(90.0, abs=1e-3)
        assert table.angle_deg == pytest.approx(90.0, abs=1e-3)
        assert table.rotate_by(-22.5) == pytest.approx(-22.5, abs=1e-3)
        assert table.position_deg == pytest.approx(67.5, abs=1e-3)
    assert jogs(emulator) == ["$J=G90 G21 A90.0000 F36000.000",
                              "$J=G90 G21 A67.5000 F36000.000"]
    assert emulator.mpos == pytest.approx([0.0, 0.0, 0.0, 67.5], abs=1e-9)  # only A turned


def test_units_per_degree_and_work_offset_on_y_of_a_3_axis_grbl() -> None:
    # A geared table on stock GRBL's Y: 2.5 GRBL units per degree, work zero 100 units in.
    with GrblEmulator(soft_limits=False) as emu:
        emu.wco = (0.0, 100.0, 0.0)
        with connect(emu, axis="Y", units_per_deg=2.5) as table:
            assert table.position_deg == pytest.approx(-40.0)  # work Y -100 units
            assert table.angle_deg == pytest.approx(320.0)
            assert table.rotate_to(30.0) == pytest.approx(70.0, abs=1e-3)  # the short way
            assert table.angle_deg == pytest.approx(30.0, abs=1e-3)
            assert table.max_speed_deg_s == pytest.approx(FEED_DEG_MIN / 60)
        # 30 deg = 75 work units = 175 machine units; the feed in units/min.
        assert jogs(emu) == ["$J=G90 G21 Y75.0000 F90000.000"]
        assert emu.mpos == pytest.approx([0.0, 175.0, 0.0], abs=1e-9)


def test_a_reversed_table_turns_the_axis_backwards(emulator: GrblEmulator) -> None:
    with connect(emulator, units_per_deg=-1.0) as table:
        assert table.rotate_to(45.0) == pytest.approx(45.0, abs=1e-3)
        assert table.angle_deg == pytest.approx(45.0, abs=1e-3)
    assert emulator.mpos[3] == pytest.approx(-45.0, abs=1e-9)


def test_a_3_axis_grbl_has_no_a_axis() -> None:
    with GrblEmulator() as emu, pytest.raises(
            DeviceError, match=r"turntable: GRBL reports 3 axes, no A axis: '<Idle\|MPos:"
                               r"0.000,0.000,0.000.*grblHAL"):
        connect(emu)


def test_wrap_around_the_shortest_way(emulator: GrblEmulator) -> None:
    with connect(emulator) as table:
        assert table.rotate_to(350.0) == pytest.approx(-10.0, abs=1e-3)
        assert table.angle_deg == pytest.approx(350.0, abs=1e-3)
        assert table.rotate_to(10.0) == pytest.approx(20.0, abs=1e-3)  # through 0, not back
        assert table.position_deg == pytest.approx(10.0, abs=1e-3)
        assert table.rotate_to(190.0) == pytest.approx(180.0, abs=1e-3)  # a half turn: +
        assert table.rotate_to(-30.0) == pytest.approx(140.0, abs=1e-3)  # -30 is 330
        assert table.rotate_to(330.0 + 720.0) == pytest.approx(0.0, abs=1e-3)  # already there
    # GRBL keeps the unwrapped position: -10, then +20 through 0, +180, +140.
    assert [float(j.split("A")[1].split()[0]) for j in jogs(emulator)] == pytest.approx(
        [-10.0, 10.0, 190.0, 330.0, 330.0])
    assert emulator.mpos[3] == pytest.approx(330.0, abs=1e-9)


@pytest.mark.parametrize(("direction", "turned", "mpos"),
                         [("positive", 340.0, 350.0), ("negative", -20.0, -370.0)])
def test_a_fixed_direction_goes_the_long_way(emulator: GrblEmulator, direction: str,
                                             turned: float, mpos: float) -> None:
    with connect(emulator, direction=direction) as table:
        assert table.rotate_to(10.0) == pytest.approx(10.0 if direction == "positive"
                                                      else -350.0, abs=1e-3)
        assert table.rotate_to(350.0) == pytest.approx(turned, abs=1e-3)
        assert table.angle_deg == pytest.approx(350.0, abs=1e-3)
    assert emulator.mpos[3] == pytest.approx(mpos, abs=1e-9)


def test_a_full_turn_in_steps_closes(emulator: GrblEmulator) -> None:
    with connect(emulator, direction="positive") as table:
        angles = []
        for k in range(1, 21):  # 20 steps of 18 deg
            table.rotate_to(18.0 * k)
            angles.append(table.angle_deg)
        assert angles[-1] == pytest.approx(0.0, abs=1e-3)
        assert table.position_deg == pytest.approx(360.0, abs=1e-3)
        assert table.rotate_by(720.0) == pytest.approx(720.0, abs=1e-3)
    assert angles[:-1] == pytest.approx([18.0 * k for k in range(1, 20)], abs=1e-3)
    assert emulator.mpos[3] == pytest.approx(1080.0, abs=1e-9)


def test_limits_turn_the_other_way_or_refuse(emulator: GrblEmulator) -> None:
    with connect(emulator, limits_deg=(0.0, 270.0)) as table:
        assert table.limits_deg == (0.0, 270.0)
        # 200 deg is 160 the short (negative) way, below 0: it goes +200 instead.
        assert table.rotate_to(200.0) == pytest.approx(200.0, abs=1e-3)
        sent = len(emulator.lines)
        with pytest.raises(DeviceError, match=r"300.000 deg is outside the limits \[0.0, 270.0\]"
                                              r" deg turning shortest from 200.000 deg"):
            table.rotate_to(300.0)  # +100 ends at 300, -260 at -60
        with pytest.raises(DeviceError, match=r"290.000 deg is outside the limits \[0.0, 270.0\]"
                                              r" deg \(nothing sent\)"):
            table.rotate_by(90.0)
        assert len(emulator.lines) == sent
        assert table.rotate_to(-90.0) == pytest.approx(70.0, abs=1e-3)  # 270, the limit
    assert emulator.mpos[3] == pytest.approx(270.0, abs=1e-9)


def test_grbls_own_travel_refuses_a_jog_with_error_15() -> None:
    with GrblEmulator(axes="XYZA", axis_travel={"A": (-5.0, 365.0)}) as emu:
        with connect(emu) as table:
            assert table.rotate_by(360.0) == pytest.approx(360.0, abs=1e-3)
            with pytest.raises(DeviceError, match=r"turntable: GRBL refused '\$J=G90 G21 "
                                                  r"A370.0000 F36000.000': error:15"):
                table.rotate_to(10.0)
            assert table.position_deg == pytest.approx(360.0, abs=1e-3)


def test_alarm_1_mid_move_then_no_move_until_unlocked(emulator: GrblEmulator) -> None:
    emulator.faults = Faults(alarm_during_move=30.0)
    with connect(emulator) as table:
        with pytest.raises(DeviceError, match=r"turntable: GRBL ALARM:1 \(hard limit triggered"):
            table.rotate_to(120.0)
        assert emulator.state == "Alarm" and emulator.move is None
        stopped = emulator.mpos[3]
        assert 30.0 <= stopped < 120.0
        sent = len(emulator.lines)
        with pytest.raises(DeviceError, match=r"in ALARM:1 \(hard limit.*; no move to "
                                              r"90.000 deg until it is homed or unlocked"):
            table.rotate_to(90.0)
        assert len(emulator.lines) == sent
        table.send("$X")
        assert table.angle_deg == pytest.approx(stopped, abs=1e-3)
        assert table.rotate_to(90.0) == pytest.approx(90.0 - stopped, abs=1e-3)


def test_a_stalled_turn(emulator: GrblEmulator) -> None:
    emulator.faults = Faults(stall_at=40.0)
    with connect(emulator) as table:
        with pytest.raises(DeviceError, match=r"turntable: stalled at 40.000 deg on the way to "
                                              r"90.000 deg \(state Jog"):
            table.rotate_to(90.0)
        assert wait_for(lambda: b"\x85" in emulator.realtime)
        assert table.rotate_to(50.0) == pytest.approx(10.0, abs=1e-3)


def test_abort_cancels_the_jog_from_another_thread(emulator: GrblEmulator) -> None:
    with connect(emulator, feed_deg_min=600.0) as table:  # 10 deg/s: 180 deg take 18 s
        def abort_once_turning() -> None:
            if wait_for(lambda: emulator.move is not None and emulator.mpos[3] > 1.0, 5.0):
                table.abort()

        aborter = threading.Thread(target=abort_once_turning)
        aborter.start()
        with pytest.raises(DeviceError, match=r"move to 180.000 deg aborted at \d+\.\d+ deg"):
            table.rotate_to(180.0)
        aborter.join()
        assert wait_for(lambda: emulator.state == "Idle")
        # One jog-cancel, no reset but the banner request of connecting (which loses no
        # position).
        assert emulator.realtime.count(b"\x85") == 1 and emulator.realtime.count(b"\x18") == 1
        assert emulator.realtime.index(b"\x18") < emulator.realtime.index(b"\x85")
        here = table.angle_deg  # kept: no reset, no alarm
        assert here == pytest.approx(emulator.mpos[3], abs=1e-3)
        assert 1.0 < here < 170.0
        assert table.rotate_to(here + 1.0) == pytest.approx(1.0, abs=1e-3)


def test_homing_is_optional() -> None:
    with GrblEmulator(axes="XYZA", soft_limits=False, homing=True) as emu:
        emu.mpos = [0.0, 0.0, 0.0, 123.0]
        with pytest.raises(DeviceError, match=r"turntable: GRBL is in alarm state .*home it "
                                              r"\(home=True\) or unlock it"):
            connect(emu)
        with connect(emu, home=True) as table:
            assert table.angle_deg == 0.0
            assert table.rotate_to(-45.0) == pytest.approx(-45.0, abs=1e-3)
        assert "$H" in emu.lines and emu.mpos[3] == pytest.approx(-45.0, abs=1e-9)


def test_bad_settings_are_refused_before_the_port_opens() -> None:
    for kw, message in [({"axis": "Q"}, "turntable axis must be one of X, Y, Z, A, B, C"),
                        ({"direction": "clockwise"}, "direction must be one of shortest"),
                        ({"units_per_deg": 0.0}, "units_per_deg != 0"),
                        ({"limits_deg": (10.0, 10.0)}, "limits need lo < hi")]:
        with pytest.raises(ValueError, match=message):
            GrblTurntable("/dev/ttyNOPE0", **kw)  # type: ignore[arg-type]


def test_rotary_target_lands_on_the_angle_the_way_it_was_asked() -> None:
    rng = random.Random(25)
    for _ in range(2000):
        here, angle = rng.uniform(-1000, 1000), rng.uniform(-1000, 1000)
        short = rotary_target(angle, from_deg=here)
        plus = rotary_target(angle, from_deg=here, direction="positive")
        minus = rotary_target(angle, from_deg=here, direction="negative")
        for target in (short, plus, minus):
            assert min(abs(wrap_deg(target) - wrap_deg(angle)),
                       360 - abs(wrap_deg(target) - wrap_deg(angle))) < 0.01 + 1e-9
        assert -180.0 < short - here <= 180.0 + 1e-9
        assert 0.0 <= plus - here < 360.0 and -360.0 < minus - here <= 0.0
    assert rotary_target(180.0, from_deg=0.0) == 180.0  # a half turn goes the + way
    assert rotary_target(359.995, from_deg=0.0, direction="positive") == 0.0  # not a turn
    assert wrap_deg(-1e-12) == 0.0 and wrap_deg(-90.0) == 270.0 and wrap_deg(725.0) == 5.0
