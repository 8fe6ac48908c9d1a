"""The service a cell PC runs: controller, journal, resume, records, notify, planning worker."""
