# Faults at scale: every kind of device fault, injected into the hotplate's emulator at a random time of a short
# stir-and-heat run with the devices over serial (the real drivers, the byte-exact emulators). Each faulted run must
# end aborted safely: heater and stirrer off by the emulator's own state (after its watchdog where the line is dead),
# the arm stopped, a complete record naming the fault.
#   chembt campaign trees/campaigns/faults.yaml --workers 2
name: faults
runs:
  experiments: [trees/campaigns/heat_stir_check.xdl]
  labs: [trees/labs/paper_lab.yaml]
  robots: [panda8]
  seeds: [0, 1, 2, 3, 4]
timeout: 10 min
faults:
  kinds: [disconnect, mute, garble, stuck_stirrer]
  devices: [hotplate]
  window: [25 s, 140 s]
