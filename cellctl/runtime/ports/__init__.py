"""The ports between the scan and the devices: one per device, typed events in, typed
commands out."""
