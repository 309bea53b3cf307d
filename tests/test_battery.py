"""The simulated vehicles' battery (sim.vehicle.Battery): drains with flight time,
speed and yaw rate; the MAVLink vehicle reports it in SYS_STATUS and BATTERY_STATUS."""
import math
import socket

import pytest

from gnuradio.gyrocopter.mavlink.link import import_mavutil
from gnuradio.gyrocopter.mavlink.simulated_vehicle import MavlinkVehicle
from gnuradio.gyrocopter.sim.vehicle import Battery, MultirotorModel


def test_the_battery_drains_with_time_speed_and_yaw_rate():
    b = Battery(capacity_s=1000.0)
    b.drain(100.0, 0.0, 0.0)                       # a hover costs its own time
    assert b.remaining_s == pytest.approx(900.0) and b.fraction == pytest.approx(0.9)
    assert b.drain_rate(10.0, math.radians(40.0)) == pytest.approx(1.25)
    b.drain(100.0, 10.0, math.radians(40.0))
    assert b.remaining_s == pytest.approx(775.0)
    assert b.time_left_s(10.0, math.radians(40.0)) == pytest.approx(620.0)
    assert b.full_v > b.voltage_v > b.empty_v and b.current_a == pytest.approx(18.0 * 1.25)
    b.drain(1e6, 0.0, 0.0)
    assert b.remaining_s == 0.0 and b.voltage_v == pytest.approx(b.empty_v)
    b.swap()
    assert b.fraction == 1.0
    with pytest.raises(ValueError, match="capacity_s"):
        Battery(capacity_s=float("nan"))


def test_the_model_drains_its_battery_as_it_flies():
    hover = MultirotorModel(battery=Battery(capacity_s=1000.0))
    fast = MultirotorModel(battery=Battery(capacity_s=1000.0))
    fast.command(10.0, 0.0, 0.0, math.radians(40.0))
    for _ in range(120):
        hover.step(0.5)
        fast.step(0.5)
    assert 1000.0 - hover.battery.remaining_s == pytest.approx(60.0)
    # 60 s at 10 m/s and 40 deg/s, less the first second's acceleration
    assert 1000.0 - fast.battery.remaining_s == pytest.approx(60.0 * 1.25, abs=1.0)
    assert MultirotorModel().battery is None        # the open-loop model: no battery


def test_the_mavlink_vehicle_reports_its_battery():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    mavutil = import_mavutil()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    clock = [0.0]                                  # the vehicle's own clock, stepped here
    vehicle = MavlinkVehicle(connections=(f"udpout:127.0.0.1:{port}",), mode="GUIDED",
                             model_kwargs={"battery": Battery(capacity_s=600.0)},
                             clock=lambda: clock[0])
    vehicle.open()
    try:
        got = {}
        for k in range(121):                       # 120 s of hover, 1 s steps
            clock[0] = float(k)
            vehicle.tick(float(k))
            while True:
                msg = gcs.recv_match(type=["SYS_STATUS", "BATTERY_STATUS"], blocking=True,
                                     timeout=0.05)
                if msg is None:
                    break
                got[msg.get_type()] = msg
    finally:
        vehicle.close()
        gcs.close()
    sys_status, battery = got["SYS_STATUS"], got["BATTERY_STATUS"]
    b = vehicle.model.battery
    assert b.remaining_s == pytest.approx(480.0, abs=1.0)
    assert sys_status.battery_remaining == battery.battery_remaining == 80
    assert sys_status.voltage_battery == pytest.approx(b.voltage_v * 1000.0, abs=20.0)
    assert battery.voltages[0] == sys_status.voltage_battery
    assert battery.time_remaining == pytest.approx(480.0, abs=2.0)
    assert battery.current_battery == pytest.approx(1800, abs=5)    # 18 A in cA
