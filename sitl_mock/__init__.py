"""sitl_mock: a mock MAVLink vehicle simulator with scripted traffic and faults."""
