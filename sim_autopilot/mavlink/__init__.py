"""The sim's MAVLink side: the endpoint, the autopilot's reports and streams, the
mission protocol, and what the companion says back."""
