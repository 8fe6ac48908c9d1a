"""Faces for people and plants: the operator screen and the OPC UA server, both fed by
the snapshot the scan publishes."""
