"""Lockstep hardware-in-the-loop: the runner, rides and scenarios, goldens, replay into the firmware."""
