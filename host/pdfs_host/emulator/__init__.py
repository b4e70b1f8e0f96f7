"""The hardware-in-the-loop emulator (`pdfs emulate`): the firmware's own C code, built for
the host with the simulation HAL (libpdfs_fw.so), in lockstep with the reference plant,
behind a virtual serial port. See docs/emulator.md.

Modules: firmware_lib (ctypes binding of sim_api.h, locating/building the library),
devices (servos, IMU mounting), plant_coupling (the plant with those devices),
faults (the --faults grammar, the byte faults, the timed schedule), fault_injection (the
timed faults applied to the running board), pty_port (pty / TCP ports), tracker_out
(the tank tracker over UDP), monitor (the conversation, read with pdfs_host.protocol),
lockstep (firmware and plant advancing together in virtual time), pacing (virtual time
against the wall clock), port_output (the board's bytes to the ports, backpressure),
flash_lock (the flash file and its lock), status (the status document and file),
runner (the loop that ties them: ports, pacing, lockstep, status).
"""
