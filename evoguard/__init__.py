"""evoguard: command-line wiring, scenario files and the offline simulator."""
