"""The hardware-in-the-loop emulator (`pdfs emulate`): the firmware's own C code, built for
the host with the simulation HAL (libpdfs_fw.so), in lockstep with the reference plant,
behind a virtual serial port. See docs/emulator.md.

Modules: firmware_lib (ctypes binding of sim_api.h, locating/building the library),
devices (servos, IMU mounting), plant_coupling (the plant with those devices),
faults (the --faults grammar and injection), pty_port (pty / TCP ports), tracker_out
(the tank tracker over UDP), monitor (the conversation, read with pdfs_host.protocol),
runner (the lockstep loop and its pacing).
"""
