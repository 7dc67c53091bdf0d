"""MAVLink <-> flight-controller translation (the only package that knows MAVLink units).

Modules: ``dialect`` (wire version and dialect, picked once), ``units`` (degE7, mm,
cm/s, cdeg, PWM, geodetic), ``telemetry`` (pure encoders), ``streams`` (message
intervals in simulation time, ArduPilot stream groups), ``inbound`` (pure
decoders with validation), ``params`` (parameter protocol), ``missions`` (mission
protocol), ``bridge`` (links, routing, acks). See docs/mavlink.md.
"""
