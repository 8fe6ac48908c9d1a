"""The scan cycle: the loop, its images, the clock and the scan-clock timers (DESIGN §8)."""
