"""The simulation harness: the in-process simulated cell and the shift over loopback buses."""
