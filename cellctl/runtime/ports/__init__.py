"""The ports between the scan and the devices: one per device, typed events in, typed
commands out (DESIGN §8).

base.py the port face (`Port`, `Health`); events.py the crossing types; cell_ports.py the one
world the scan talks to; robot_port.py + robot_map.py + robot_backends.py (+ robot_poller.py)
the robot; panel_port.py + panel_bus.py the panel; wrist_port.py the wrist stream;
planner_port.py the planning worker; bus_world.py the bus back-ends' world (the simulated
cell's is runtime/sim/world.py)."""
