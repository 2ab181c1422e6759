"""The daemon: systemd notify/watchdog, control socket, signals, journald logs."""
