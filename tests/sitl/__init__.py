"""Tests against real autopilots in software-in-the-loop (issue 11)."""
