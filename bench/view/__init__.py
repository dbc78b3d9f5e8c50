"""Telemetry into rerun: fields, geometry and layout, the logger, the tap, the viewer, recordings."""
