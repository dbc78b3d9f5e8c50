"""The pytest plugin and the helpers tests share: reference models, the host core's binding, a
pty front, booting the firmware in simavr."""
