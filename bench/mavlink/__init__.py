"""MAVLink on a Link: frame splitting, the tlog format, the `Mav` endpoint."""
